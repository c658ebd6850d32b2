"""Pairwise comparisons of the repeated-measures analysis: Bonferroni / Holm p adjustment, paired
t-test post-hocs with Cohen's d_z and 95% CIs, and the non-parametric check (Friedman test with
Kendall's W and its Wilcoxon signed-rank post-hocs with rank-biserial r).
"""

from __future__ import annotations

import math
from itertools import combinations

import numpy as np
import pandas as pd
from scipy import stats as sps

from study.analysis.bayes import log10_bf10
from study.analysis.rm_results import Comparison, Friedman, WilcoxonComparison
from study.analysis.signed_rank import exact_p_with_ties, scipy_uses_permutation
from study.errors import UserError

PADJUST_METHODS = ("bonf", "holm")


def adjust_p(p: list[float], method: str) -> list[float]:
    """Bonferroni or Holm adjusted p-values (capped at 1)."""
    if method not in PADJUST_METHODS:
        raise UserError(f"--padjust must be one of {', '.join(PADJUST_METHODS)}, got {method!r}.")
    m = len(p)
    if method == "bonf":
        return [min(1.0, x * m) for x in p]
    order = sorted(range(m), key=lambda i: p[i])
    out = [0.0] * m
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p[i]))
        out[i] = running
    return out


def paired_tests(wide: pd.DataFrame, padjust: str = "bonf", alpha: float = 0.05) -> list[Comparison]:
    """All pairwise paired t-tests (a - b, in condition order) with adjusted p, d_z and the JZS
    Bayes factor BF10 (study.analysis.bayes)."""
    y = wide.to_numpy(float)
    n = y.shape[0]
    tcrit = float(sps.t.ppf(0.975, n - 1))
    rows = []
    for i, j in combinations(range(y.shape[1]), 2):
        d = y[:, i] - y[:, j]
        md, sd = float(d.mean()), float(d.std(ddof=1))
        se = sd / math.sqrt(n)
        t = md / se
        p = float(2 * sps.t.sf(abs(t), n - 1))
        rows.append([str(wide.columns[i]), str(wide.columns[j]), n, md, sd, se,
                     md - tcrit * se, md + tcrit * se, t, n - 1, p, md / sd])
    p_adj = adjust_p([r[10] for r in rows], padjust)
    log_bf = log10_bf10([r[8] for r in rows], n)
    return [Comparison(*r[:11], p_adj=pa, cohen_dz=r[11], significant=bool(pa < alpha),
                       bf10=10.0 ** float(lb) if lb < 300 else None, log10_bf10=float(lb))
            for r, pa, lb in zip(rows, p_adj, log_bf, strict=True)]


def friedman(wide: pd.DataFrame, padjust: str = "bonf", alpha: float = 0.05) -> Friedman:
    """Friedman chi-square (tie-corrected), Kendall's W, and Wilcoxon signed-rank post-hocs.

    Computed here rather than with scipy so that two conditions work too.
    """
    y = wide.to_numpy(float)
    n, k = y.shape
    ranks = sps.rankdata(y, axis=1)
    q = 12.0 / (n * k * (k + 1)) * float(np.sum(ranks.sum(axis=0) ** 2)) - 3.0 * n * (k + 1)
    # tie correction: sum of (t^3 - t) over the runs of equal values within each subject's row
    srt = np.sort(y, axis=1)
    starts = np.ones_like(srt, dtype=bool)
    starts[:, 1:] = srt[:, 1:] != srt[:, :-1]
    runs = np.bincount(np.cumsum(starts.ravel()) - 1).astype(float)
    ties = float(np.sum(runs**3 - runs))
    chi2 = q / (1.0 - ties / (n * k * (k * k - 1)))
    p = float(sps.chi2.sf(chi2, k - 1))
    return Friedman(chi2=chi2, df=k - 1, p=p, kendall_w=chi2 / (n * (k - 1)),
                    posthoc=_wilcoxon_posthoc(wide, padjust, alpha))


def _wilcoxon_posthoc(wide: pd.DataFrame, padjust: str, alpha: float) -> list[WilcoxonComparison]:
    """Two-sided Wilcoxon signed-rank tests for every pair (zero differences dropped)."""
    y = wide.to_numpy(float)
    rows = []
    for i, j in combinations(range(y.shape[1]), 2):
        d = y[:, i] - y[:, j]
        nz = d[d != 0]
        ranks = sps.rankdata(np.abs(nz))
        r_plus, r_minus = float(ranks[nz > 0].sum()), float(ranks[nz < 0].sum())
        if nz.size and scipy_uses_permutation(d):  # counted exactly: SciPy would enumerate 2^n flips
            stat, p = min(r_plus, r_minus), exact_p_with_ties(d)
        else:
            res = sps.wilcoxon(y[:, i], y[:, j], zero_method="wilcox", alternative="two-sided")
            stat, p = float(res.statistic), float(res.pvalue)
        rbc = (r_plus - r_minus) / (r_plus + r_minus)
        rows.append([str(wide.columns[i]), str(wide.columns[j]), int(nz.size),
                     int(d.size - nz.size), stat, p, rbc])
    p_adj = adjust_p([r[5] for r in rows], padjust)
    return [WilcoxonComparison(*r[:6], p_adj=pa, rank_biserial=r[6],
                               significant=bool(pa < alpha))
            for r, pa in zip(rows, p_adj, strict=True)]
