"""Power by simulation from the fitted mixed model (a parametric bootstrap, as R's simr does).

The mixed model of a finished study (`study.analysis.mixed`: condition means, subject, episode
and residual variances) generates new studies of n participants with the study's number of
episodes per participant:

    y[s, i, e, c] = mean[c] + u[s, i] + v[s, i, e] + eps[s, i, e, c]

and each simulated study is analysed as the report analyses a study: the one-way RM-ANOVA on
the participant means (uncorrected, or Greenhouse-Geisser corrected where Mauchly's test rejects
sphericity or cannot be run) and the paired t-test of every pair of conditions with the same
Bonferroni / Holm adjustment. Everything is vectorised over the simulations (closed forms: sums
of squares, covariance matrices of the contrasts, t statistics), so 500 simulations x 6 sizes
take well under a second; the mixed model is fitted once, to the study, not to every simulated
study. Power is the share of simulated studies whose (adjusted) p is below alpha, with a Wilson
score interval for its Monte-Carlo error.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from itertools import combinations

import numpy as np
from scipy import stats as sps

from study.analysis.anova import mauchly_chi2, orthonormal_contrasts
from study.analysis.mixed import MixedFit
from study.analysis.posthoc import adjust_p

OMNIBUS = "omnibus"
CHUNK_VALUES = 4_000_000  # simulated values generated at once (memory: 32 MB)


@dataclass(frozen=True)
class PowerModel:
    """What the simulation draws from: the condition means and the three variances."""

    conditions: tuple[str, ...]
    means: tuple[float, ...]
    var_subject: float
    var_episode: float
    var_residual: float
    episodes: int  # per participant (every condition in every episode)

    @classmethod
    def from_fit(cls, fit: MixedFit) -> PowerModel:
        """The fitted model of a study: means from the fixed effects (reference + its
        differences), variances as estimated, the study's episodes per participant."""
        base = fit.fixed[0].estimate
        means = (base, *(base + fe.estimate for fe in fit.fixed[1:]))
        episodes = 1 if fit.n_episodes is None else max(1, round(fit.n_episodes / fit.n_subjects))
        return cls(tuple(fit.conditions), means, fit.var_subject, fit.var_episode or 0.0,
                   fit.var_residual, episodes)

    def pairs(self) -> list[tuple[str, str]]:
        return [(self.conditions[i], self.conditions[j])
                for i, j in combinations(range(len(self.conditions)), 2)]


@dataclass(frozen=True)
class PowerRow:
    """The power of one test at one number of participants."""

    participants: int
    test: str  # OMNIBUS or "a - b"
    hits: int
    simulations: int
    power: float
    ci95_low: float
    ci95_high: float


def wilson(hits: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The Wilson score interval of a proportion hits / n."""
    p = hits / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def simulate_means(model: PowerModel, n: int, sims: int, rng: np.random.Generator) -> np.ndarray:
    """Simulated participant means (sims x n x k): studies drawn at the episode level, each
    participant's episodes then averaged as the report averages them."""
    k, e = len(model.means), model.episodes
    y = rng.normal(0.0, math.sqrt(model.var_residual), (sims, n, e, k))
    y += rng.normal(0.0, math.sqrt(model.var_episode), (sims, n, e, 1))
    y += rng.normal(0.0, math.sqrt(model.var_subject), (sims, n, 1, 1))
    return y.mean(axis=2) + np.asarray(model.means)


def omnibus_p(y: np.ndarray, alpha: float) -> np.ndarray:
    """The p of the RM-ANOVA the report reports, per simulated study (y: sims x n x k): the
    uncorrected F, or the Greenhouse-Geisser corrected one where Mauchly's test rejects
    sphericity (p < alpha) or cannot be run (n - 1 < k - 1, or a singular covariance)."""
    s, n, k = y.shape
    yc = y - y.mean(axis=(1, 2), keepdims=True)
    row, col = yc.mean(axis=2, keepdims=True), yc.mean(axis=1, keepdims=True)
    ss_effect = n * np.sum(col**2, axis=(1, 2))
    ss_error = np.sum((yc - row - col) ** 2, axis=(1, 2))
    df1, df2 = k - 1, (n - 1) * (k - 1)
    F = (ss_effect / df1) / (ss_error / df2)
    p_unc = sps.f.sf(F, df1, df2)
    if k == 2:
        return p_unc
    z = y @ orthonormal_contrasts(k)
    z -= z.mean(axis=1, keepdims=True)
    m = np.einsum("sia,sib->sab", z, z) / (n - 1)
    q = k - 1
    tr, tr2 = np.trace(m, axis1=1, axis2=2), np.einsum("sab,sba->s", m, m)
    gg = np.clip(tr**2 / (q * tr2), 1.0 / q, 1.0)
    use_gg = np.ones(s, bool)
    if n - 1 >= q:
        w = np.linalg.det(m * (q / tr)[:, None, None])
        testable = w > 1e-14
        _, _, p_mauchly = mauchly_chi2(np.clip(w, 1e-300, 1.0), n - 1, q)
        use_gg = ~testable | (p_mauchly < alpha)
    return np.where(use_gg, sps.f.sf(F, df1 * gg, df2 * gg), p_unc)


def adjust(p: np.ndarray, method: str) -> np.ndarray:
    """Bonferroni or Holm adjustment along the last axis (as study.analysis.posthoc.adjust_p)."""
    m = p.shape[-1]
    if method == "bonf":
        return np.minimum(1.0, p * m)
    order = np.argsort(p, axis=-1, kind="stable")
    ranked = np.take_along_axis(p, order, axis=-1) * (m - np.arange(m))
    ranked = np.minimum(1.0, np.maximum.accumulate(ranked, axis=-1))
    out = np.empty_like(p)
    np.put_along_axis(out, order, ranked, axis=-1)
    return out


def pair_p(y: np.ndarray) -> np.ndarray:
    """Unadjusted p of the paired t-test of every pair of conditions (sims x pairs)."""
    _, n, k = y.shape
    i, j = np.triu_indices(k, 1)
    d = y[:, :, i] - y[:, :, j]
    t = d.mean(axis=1) / (d.std(axis=1, ddof=1) / math.sqrt(n))
    return 2.0 * sps.t.sf(np.abs(t), n - 1)


def power_at(model: PowerModel, n: int, sims: int, rng: np.random.Generator, alpha: float,
             padjust: str) -> list[PowerRow]:
    """The power of the omnibus test and of every pair with n participants."""
    per = max(1, CHUNK_VALUES // (n * model.episodes * len(model.means)))
    hits = np.zeros(1 + len(model.pairs()), int)
    for start in range(0, sims, per):
        y = simulate_means(model, n, min(per, sims - start), rng)
        hits[0] += int(np.sum(omnibus_p(y, alpha) < alpha))
        hits[1:] += np.sum(adjust(pair_p(y), padjust) < alpha, axis=0)
    tests = [OMNIBUS, *(f"{a} - {b}" for a, b in model.pairs())]
    return [PowerRow(n, test, int(h), sims, h / sims, *wilson(int(h), sims))
            for test, h in zip(tests, hits, strict=True)]


def power_curve(model: PowerModel, sizes: list[int], sims: int, seed: int, alpha: float = 0.05,
                padjust: str = "bonf", stream: int = 0,
                progress: Callable[[], None] | None = None) -> list[PowerRow]:
    """`power_at` for every number of participants; each size draws from its own generator
    (seed, stream, n), so a size's result does not depend on the others asked for."""
    adjust_p([], padjust)  # an unknown method is refused before any simulation
    rows = []
    for n in sizes:
        rows += power_at(model, n, sims, np.random.default_rng([seed, stream, n]), alpha, padjust)
        if progress is not None:
            progress()
    return rows


def seconds(sizes: list[int], sims: int, model: PowerModel) -> float:
    """The expected time of `power_curve` (about 60 ns per simulated value on 2 cores)."""
    return 6e-8 * sims * sum(sizes) * model.episodes * len(model.means) * max(2, len(model.means))
