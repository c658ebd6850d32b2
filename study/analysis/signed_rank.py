"""The exact two-sided p-value of the Wilcoxon signed-rank test when the differences have ties or
zeros, counted rather than enumerated.

SciPy (1.17) answers such a sample of at most 13 differences with a permutation test over all
2^n sign flips, which takes about a second per comparison. Under the null every non-zero
difference is positive or negative with probability 1/2, independently, so the null distribution
of R+ (the sum of the positive differences' ranks) is the distribution of a subset sum of the
ranks. Mid-ranks are multiples of 1/2, so the doubled ranks are integers and the distribution is a
polynomial product, counted exactly in O(n * sum of ranks). The p-value is SciPy's:
2 * min(P(R+ <= r), P(R+ >= r)), capped at 1 (a flipped zero changes nothing, so counting over the
non-zero differences gives the same fractions).
"""

from __future__ import annotations

import numpy as np
from scipy import stats as sps


def null_counts(doubled_ranks: np.ndarray) -> np.ndarray:
    """counts[s]: how many of the 2^n sign assignments give a doubled R+ of s (integer ranks)."""
    counts = np.zeros(int(doubled_ranks.sum()) + 1, dtype=np.int64)
    counts[0] = 1
    for r in doubled_ranks.astype(np.int64):
        shifted = np.zeros_like(counts)
        shifted[r:] = counts[:counts.size - r]
        counts += shifted
    return counts


def exact_p_with_ties(d: np.ndarray) -> float:
    """The exact two-sided signed-rank p-value of the paired differences `d` (zeros dropped,
    mid-ranks for ties), as SciPy's permutation test gives it."""
    nz = d[d != 0]
    if nz.size == 0:
        return 1.0
    doubled = np.rint(2 * sps.rankdata(np.abs(nz))).astype(np.int64)
    counts = null_counts(doubled)
    observed = int(doubled[nz > 0].sum())
    total = float(2 ** nz.size)
    less = counts[:observed + 1].sum() / total
    greater = counts[observed:].sum() / total
    return float(min(1.0, 2 * min(less, greater)))


def scipy_uses_permutation(d: np.ndarray) -> bool:
    """Whether `scipy.stats.wilcoxon(..., method="auto")` answers `d` by a permutation test: ties
    or zeros among at most 13 differences (the case `exact_p_with_ties` counts instead)."""
    nz = d[d != 0]
    ties = nz.size > 0 and np.unique(np.abs(nz)).size < nz.size
    return d.size <= 13 and (ties or nz.size < d.size)
