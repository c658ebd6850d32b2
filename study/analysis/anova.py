"""The omnibus one-way repeated-measures ANOVA: descriptives, F from the sums of squares, effect
sizes, and sphericity (Mauchly's test, Greenhouse-Geisser / Huynh-Feldt / lower-bound epsilons
with their corrected df and p).

F, df and p come from the sums of squares (memory proportional to the data); statsmodels
`AnovaRM` is only the cross-check in the tests.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy import stats as sps

from study.analysis.rm_results import Anova, Descriptive, Sphericity


def descriptives(wide: pd.DataFrame) -> list[Descriptive]:
    """n, mean, SD (n-1), SE and t-based 95% CI per condition."""
    n = wide.shape[0]
    tcrit = float(sps.t.ppf(0.975, n - 1))
    out = []
    for cond in wide.columns:
        y = wide[cond].to_numpy(float)
        m, sd = float(y.mean()), float(y.std(ddof=1))
        se = sd / math.sqrt(n)
        out.append(Descriptive(str(cond), n, m, sd, se, m - tcrit * se, m + tcrit * se))
    return out


def rm_anova(wide: pd.DataFrame) -> Anova:
    """The one-way RM ANOVA from sums of squares: F, df, p and effect sizes.

    Validation (`_check_matrix`) guarantees that the squares neither overflow nor underflow.
    The error SS is summed from the residuals, not by subtraction, so it keeps its precision.
    """
    y = wide.to_numpy(float)
    n, k = y.shape
    yc = y - y.mean()
    row, col = yc.mean(axis=1, keepdims=True), yc.mean(axis=0, keepdims=True)
    ss_total = float(np.sum(yc**2))
    ss_effect = float(n * np.sum(col**2))
    ss_subjects = float(k * np.sum(row**2))
    ss_error = float(np.sum((yc - row - col) ** 2))
    df1, df2 = float(k - 1), float((n - 1) * (k - 1))
    F = (ss_effect / df1) / (ss_error / df2)
    p = float(sps.f.sf(F, df1, df2))
    return Anova(F=F, df1=df1, df2=df2, p=p, ss_effect=ss_effect, ss_error=ss_error,
                 ss_subjects=ss_subjects, ss_total=ss_total, ms_effect=ss_effect / df1,
                 ms_error=ss_error / df2, eta2_partial=ss_effect / (ss_effect + ss_error),
                 eta2_generalised=ss_effect / (ss_effect + ss_subjects + ss_error))


def orthonormal_contrasts(k: int) -> np.ndarray:
    """A k x (k-1) matrix of orthonormal contrasts (normalised Helmert)."""
    c = np.zeros((k, k - 1))
    for j in range(1, k):
        c[:j, j - 1] = 1.0
        c[j, j - 1] = -float(j)
        c[:, j - 1] /= np.linalg.norm(c[:, j - 1])
    return c


def _epsilons(m: np.ndarray, n: int) -> tuple[float, float | None, float]:
    """Greenhouse-Geisser, uncapped Huynh-Feldt (1976, as SPSS; None where its denominator is
    <= 0, i.e. n too small, where the capped value is 1) and lower-bound epsilon."""
    p = m.shape[0]
    gg = float(np.trace(m) ** 2 / (p * np.trace(m @ m)))
    gg = min(1.0, max(gg, 1.0 / p))  # its bounds; rounding can step outside (n = 2: rank 1)
    denom = p * (n - 1 - p * gg)
    hf = float((n * p * gg - 2) / denom) if denom > 0 else None
    return gg, hf, 1.0 / p


def _mauchly(m: np.ndarray, n: int) -> tuple[float, float, int, float] | str:
    """Mauchly's W, chi-square, df and p; or the reason the test is impossible."""
    p = m.shape[0]
    if n - 1 < p:
        return (f"Mauchly's test needs at least as many subjects as conditions "
                f"(n = {n}, k = {p + 1})")
    w = float(np.linalg.det(m * (p / float(np.trace(m)))))  # det(m) / (tr(m) / p)^p
    if w <= 1e-14:
        return "the covariance matrix of the contrasts is singular (W = 0)"
    w = min(w, 1.0)
    dof = p * (p + 1) // 2 - 1
    if dof == 0:
        return (1.0, 0.0, 0, 1.0)
    return (w, *_mauchly_chi2(w, n - 1, p))


def _mauchly_chi2(w: float, nu: int, p: int) -> tuple[float, int, float]:
    """Chi-square, df and p of Mauchly's W (`mauchly_chi2` for one W)."""
    chi2, dof, pr = mauchly_chi2(np.asarray(w, float), nu, p)
    return float(chi2), dof, float(pr)


def mauchly_chi2(w: np.ndarray, nu: int, p: int) -> tuple[np.ndarray, int, np.ndarray]:
    """Chi-square, df and p of Mauchly's W (an array of them: study.analysis.power tests
    thousands at once) with the second-order term of R's `mauchly.test`.

    `nu` is the error df (n - 1) and `p` the number of orthonormal contrasts (k - 1). Like R
    (and unlike Anderson 2003, who writes 3p), the linear term of the correction uses the
    number of conditions k = p + 1; the difference is in the fourth decimal of p at most.
    """
    rho = 1 - (2 * p * p + p + 2) / (6 * p * nu)
    w2 = (p + 2) * (p - 1) * (p - 2) * (2 * p**3 + 6 * p * p + 3 * (p + 1) + 2) / (
        288 * (nu * p * rho) ** 2)
    chi2 = -nu * rho * np.log(w)
    dof = p * (p + 1) // 2 - 1
    pr1, pr2 = sps.chi2.sf(chi2, dof), sps.chi2.sf(chi2, dof + 4)
    return chi2, dof, np.clip(pr1 + w2 * (pr2 - pr1), 0.0, 1.0)


def sphericity(wide: pd.DataFrame, anova: Anova, alpha: float = 0.05) -> Sphericity:
    """Mauchly's test and GG/HF/LB epsilons with their corrected df and p."""
    y = wide.to_numpy(float)
    n, k = y.shape
    y = (y - y.mean()) / np.max(np.abs(y - y.mean()))  # epsilons and W are scale-free
    c = orthonormal_contrasts(k)
    m = c.T @ np.cov(y, rowvar=False, ddof=1) @ c
    gg, hf_raw, lb = _epsilons(m, n)
    hf = 1.0 if hf_raw is None else min(hf_raw, 1.0)
    test = _mauchly(m, n)

    def corrected(eps: float) -> tuple[float, float, float]:
        d1, d2 = anova.df1 * eps, anova.df2 * eps
        return d1, d2, float(sps.f.sf(anova.F, d1, d2))

    (g1, g2, pg), (h1, h2, ph) = corrected(gg), corrected(hf)
    common = dict(eps_gg=gg, eps_hf=hf, eps_hf_uncapped=hf_raw, eps_lb=lb, df1_gg=g1,
                  df2_gg=g2, p_gg=pg, df1_hf=h1, df2_hf=h2, p_hf=ph)
    if isinstance(test, str):
        return Sphericity(testable=False, reason=test, mauchly_w=None, chi2=None, df=None,
                          p=None, violated=None, **common)
    w, chi2, dof, p = test
    return Sphericity(testable=True, reason=None, mauchly_w=w, chi2=chi2, df=dof, p=p,
                      violated=bool(p < alpha), **common)
