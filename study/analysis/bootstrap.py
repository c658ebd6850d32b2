"""Seeded percentile-bootstrap confidence intervals of a mean, for measures that cannot be negative.

A KL divergence is >= 0 and its participant means are skewed, so the normal-theory interval
mean ± t·SE can reach below 0 (with 2 participants, t(.975, 1) = 12.7). The percentile bootstrap
interval of the mean lies between the smallest and the largest observed value, so it respects the
measure's range. Each interval draws its resamples from a generator seeded by `SEED` and the
interval's own key (task, measure, method, step), so it does not change when other intervals are
added or computed in another order.
"""

from __future__ import annotations

import zlib

import numpy as np

SEED = 20261222  #: the base seed of every bootstrap interval of the report
N_BOOT = 2000  #: resamples per interval (Efron & Tibshirani 1993: 1,000-2,000 for percentile intervals)
LEVEL = 0.95
_CHUNK = 4_000_000  # resampled values held at once (bounds the memory for large studies)

METHOD_TEXT = (f"percentile bootstrap over participants ({N_BOOT:,} resamples, seeded), which "
               "stays within the range of the data")


def is_kl(measure: str) -> bool:
    """Whether a measure is a KL divergence (its name ends in `_kl`), i.e. bounded below by 0."""
    return measure.endswith("_kl")


def bootstrap_ci(values: np.ndarray | list[float], key: str, level: float = LEVEL,
                 n_boot: int = N_BOOT) -> tuple[float, float]:
    """The percentile-bootstrap `level` CI of the mean of `values`, seeded by `key`.

    One value (or all equal) gives the degenerate interval [mean, mean]."""
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return float("nan"), float("nan")
    mean = float(v.mean())
    if v.size == 1 or np.ptp(v) == 0:
        return mean, mean
    rng = np.random.default_rng([SEED, zlib.crc32(key.encode("utf-8"))])
    rows = max(1, _CHUNK // v.size)
    means = np.concatenate([v[rng.integers(0, v.size, size=(min(rows, n_boot - i), v.size), dtype=np.int32)].mean(axis=1)
                            for i in range(0, n_boot, rows)])
    alpha = (1.0 - level) / 2.0
    lo, hi = np.quantile(means, [alpha, 1.0 - alpha])
    return float(lo), float(hi)
