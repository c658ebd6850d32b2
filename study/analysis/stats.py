"""One-way repeated-measures statistics for the human study (SPEC §7).

`analyze()` takes a tidy table (one row per subject x condition, or several rows with an
explicit aggregation) and returns an `RMAnalysis`: the repeated-measures ANOVA (F, df and p),
sums of squares, partial and generalised eta squared, Mauchly's
test, Greenhouse-Geisser / Huynh-Feldt / lower-bound epsilons with corrected p, paired t-test
post-hocs (Bonferroni or Holm), Cohen's d_z with 95% CIs, and the Friedman test with Wilcoxon
post-hocs. Every input problem that makes AnovaRM or pingouin return NaN or a silently
averaged number is refused here with a `UserError` (or, for missing cells, handled by
complete-case deletion that is reported in the result).

F, df and p come from the sums of squares (memory proportional to the data: 10,000 subjects x
5 conditions in well under a second). statsmodels `AnovaRM` regresses on one dummy per subject
(memory quadratic in n), so it is used only as the cross-check in tests/test_stats.py.
"""

from __future__ import annotations

import math
import sys
from dataclasses import asdict, dataclass, field
from itertools import combinations
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats as sps

from study.errors import UserError

PADJUST_METHODS = ("bonf", "holm")
MISSING_POLICIES = ("drop", "error")
AGGREGATIONS = (None, "mean")
SCHEMA = "leapt-study.analysis.stats/1"


# --------------------------------------------------------------------------- data classes


@dataclass
class Prepared:
    """A validated subjects x conditions matrix and what was done to get it."""

    wide: pd.DataFrame
    dv: str
    within: str
    subject: str
    source: str | None
    n_rows: int
    aggregation: str | None = None
    n_nan_rows_ignored: int = 0
    dropped_subjects: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def conditions(self) -> list[str]:
        """Condition labels, in analysis order."""
        return [str(c) for c in self.wide.columns]

    @property
    def n(self) -> int:
        """Number of complete subjects analysed."""
        return int(self.wide.shape[0])

    @property
    def k(self) -> int:
        """Number of conditions."""
        return int(self.wide.shape[1])


@dataclass
class Descriptive:
    """n, mean, SD, SE and the t-based 95% CI of one condition."""

    condition: str
    n: int
    mean: float
    sd: float
    se: float
    ci95_low: float
    ci95_high: float


@dataclass
class Anova:
    """The omnibus repeated-measures ANOVA (uncorrected), with sums of squares."""

    F: float
    df1: float
    df2: float
    p: float
    ss_effect: float
    ss_error: float
    ss_subjects: float
    ss_total: float
    ms_effect: float
    ms_error: float
    eta2_partial: float
    eta2_generalised: float


@dataclass
class Sphericity:
    """Mauchly's test and the epsilon corrections."""

    testable: bool
    reason: str | None
    mauchly_w: float | None
    chi2: float | None
    df: int | None
    p: float | None
    violated: bool | None
    eps_gg: float
    eps_hf: float
    eps_hf_uncapped: float | None  # None: undefined (its denominator p (n - 1 - p eps_gg) <= 0)
    eps_lb: float
    df1_gg: float
    df2_gg: float
    p_gg: float
    df1_hf: float
    df2_hf: float
    p_hf: float


@dataclass
class Comparison:
    """One paired t-test between conditions a and b (difference = a - b)."""

    a: str
    b: str
    n: int
    mean_diff: float
    sd_diff: float
    se_diff: float
    ci95_low: float
    ci95_high: float
    t: float
    df: int
    p_unc: float
    p_adj: float
    cohen_dz: float
    significant: bool


@dataclass
class WilcoxonComparison:
    """One Wilcoxon signed-rank post-hoc between conditions a and b."""

    a: str
    b: str
    n: int
    n_zero_diffs: int
    W: float
    p_unc: float
    p_adj: float
    rank_biserial: float
    significant: bool


@dataclass
class Friedman:
    """The Friedman test (tie-corrected chi-square) with Kendall's W."""

    chi2: float
    df: int
    p: float
    kendall_w: float
    posthoc: list[WilcoxonComparison]


@dataclass
class RMAnalysis:
    """Everything `leapt-study stats` and the report print."""

    prepared: Prepared
    descriptives: list[Descriptive]
    anova: Anova
    sphericity: Sphericity
    correction: str
    padjust: str
    alpha: float
    posthoc: list[Comparison]
    friedman: Friedman

    @property
    def reported_df(self) -> tuple[float, float]:
        """Numerator and denominator df of the reported (possibly GG-corrected) test."""
        if self.correction == "greenhouse-geisser":
            return self.sphericity.df1_gg, self.sphericity.df2_gg
        return self.anova.df1, self.anova.df2

    @property
    def reported_p(self) -> float:
        """p of the reported (possibly GG-corrected) test."""
        if self.correction == "greenhouse-geisser":
            return self.sphericity.p_gg
        return self.anova.p

    def to_dict(self) -> dict[str, Any]:
        """Every figure under the stable keys documented in docs/STATS.md (the APA sentences
        are presentation: `study.analysis.apa.lines` adds them where a command prints JSON)."""
        prep = self.prepared
        df1, df2 = self.reported_df
        return {
            "schema": SCHEMA,
            "input": {
                "file": prep.source,
                "dv": prep.dv,
                "within": prep.within,
                "subject": prep.subject,
                "conditions": prep.conditions,
                "n_rows": prep.n_rows,
                "n_subjects": prep.n,
                "n_dropped": len(prep.dropped_subjects),
                "dropped_subjects": prep.dropped_subjects,
                "aggregation": prep.aggregation,
                "n_nan_rows_ignored": prep.n_nan_rows_ignored,
                "notes": prep.notes,
            },
            "descriptives": [asdict(d) for d in self.descriptives],
            "anova": {
                **asdict(self.anova),
                "correction": self.correction,
                "df1_reported": df1,
                "df2_reported": df2,
                "p_reported": self.reported_p,
            },
            "sphericity": asdict(self.sphericity),
            "posthoc": {
                "test": "paired t",
                "padjust": self.padjust,
                "alpha": self.alpha,
                "comparisons": [asdict(c) for c in self.posthoc],
            },
            "friedman": {
                "chi2": self.friedman.chi2,
                "df": self.friedman.df,
                "p": self.friedman.p,
                "kendall_w": self.friedman.kendall_w,
                "posthoc": {
                    "test": "Wilcoxon signed-rank",
                    "padjust": self.padjust,
                    "alpha": self.alpha,
                    "comparisons": [asdict(c) for c in self.friedman.posthoc],
                },
            },
        }


# --------------------------------------------------------------------------- validation


def _where(source: str | None) -> str:
    """'in FILE' or 'in the input table'."""
    return f"in {source}" if source else "in the input table"


def _check_columns(df: pd.DataFrame, cols: dict[str, str], source: str | None) -> None:
    """Every named column must exist and the three names must differ."""
    for role, col in cols.items():
        if col not in df.columns:
            have = ", ".join(map(str, df.columns))
            raise UserError(
                f"column '{col}' (--{role}) is not {_where(source)}; columns are: {have}; "
                f"pass one of them as --{role}."
            )
    if len(set(cols.values())) != len(cols):
        raise UserError(
            f"--dv, --within and --subject must name three different columns {_where(source)}, "
            f"got {', '.join(cols.values())}."
        )
    if len(df) == 0:
        raise UserError(f"the table {_where(source)} has no data rows; export the results first.")


def _check_labels(df: pd.DataFrame, col: str, role: str, source: str | None) -> None:
    """Subject and condition labels must be present in every row."""
    bad = df[col].isna() | (df[col].astype(str).str.strip() == "")
    if bad.any():
        rows = ", ".join(str(i + 2) for i in np.flatnonzero(bad.to_numpy())[:5])
        raise UserError(
            f"column '{col}' (--{role}) {_where(source)} is empty in row(s) {rows} "
            f"(file line numbers); fill in the {role} label or delete those rows."
        )


def _numeric_dv(df: pd.DataFrame, dv: str, source: str | None) -> pd.Series:
    """The dv as floats; non-numeric text and infinities are refused, NaN means missing."""
    raw = df[dv]
    values = pd.to_numeric(raw, errors="coerce").astype(float)
    text = values.isna() & raw.notna() & (raw.astype(str).str.strip().str.lower() != "nan")
    text &= raw.astype(str).str.strip() != ""
    if text.any():
        i = int(np.flatnonzero(text.to_numpy())[0])
        raise UserError(
            f"column '{dv}' (--dv) {_where(source)} holds non-numeric value {raw.iloc[i]!r} in "
            f"row {i + 2} (file line) and {int(text.sum())} such row(s) in all; "
            "fix or delete them so that every value is a number."
        )
    inf = np.isinf(values.to_numpy())
    if inf.any():
        i = int(np.flatnonzero(inf)[0])
        raise UserError(
            f"column '{dv}' (--dv) {_where(source)} holds an infinite value in row {i + 2} "
            "(file line); replace it with a finite number or leave the cell empty (missing)."
        )
    return values


def _resolve_order(levels: list[str], order: list[str] | None, within: str,
                   source: str | None) -> list[str]:
    """The condition order: `order` if given (must match the levels exactly), else first seen."""
    if order is None:
        return levels
    order = [str(o) for o in order]
    unknown = [o for o in order if o not in levels]
    missing = [lv for lv in levels if lv not in order]
    if unknown or missing or len(set(order)) != len(order):
        raise UserError(
            f"the condition order for column '{within}' (--within) {_where(source)} must list "
            f"each level once; levels are {', '.join(levels)}"
            + (f"; unknown: {', '.join(unknown)}" if unknown else "")
            + (f"; not listed: {', '.join(missing)}" if missing else "")
            + "; fix --order."
        )
    return order


def _to_cells(df: pd.DataFrame, dv: str, within: str, subject: str, aggregation: str | None,
              source: str | None) -> tuple[pd.DataFrame, int]:
    """One value per subject x condition: refuse duplicates unless aggregation='mean'."""
    counts = df.groupby([subject, within], sort=False).size()
    dup = counts[counts > 1]
    if len(dup) and aggregation is None:
        (s, c), m = dup.index[0], int(dup.iloc[0])
        raise UserError(
            f"{_where(source).capitalize()}, subject '{s}' has {m} rows for {within} = '{c}' "
            f"({len(dup)} subject x condition cell(s) have duplicates); keep one row per cell "
            "or pass --aggregate mean to average them explicitly."
        )
    n_nan = int(df[dv].isna().sum()) if aggregation else 0
    cells = df.groupby([subject, within], sort=False)[dv].mean().reset_index()
    return cells, n_nan


def _complete_cases(wide: pd.DataFrame, missing: str, within: str, subject: str,
                    source: str | None) -> tuple[pd.DataFrame, list[str]]:
    """Drop subjects with a missing cell (reported), or refuse when missing='error'."""
    incomplete = wide.isna().any(axis=1)
    dropped = [str(s) for s in wide.index[incomplete]]
    if dropped and missing == "error":
        s = dropped[0]
        lacking = [str(c) for c in wide.columns[wide.loc[wide.index[incomplete][0]].isna()]]
        raise UserError(
            f"{_where(source).capitalize()}, subject '{s}' ({subject}) has no value for "
            f"{within} = {', '.join(lacking)} ({len(dropped)} incomplete subject(s)); add the "
            "missing rows or pass --missing drop to analyse complete cases only."
        )
    return wide.loc[~incomplete], dropped


# Sums of squares of values up to _huge(size) in magnitude stay finite (with a 4x margin for the
# paired differences); spreads below _TINY would make the squares subnormal (precision lost).
_TINY = 1e-150


def _huge(size: int) -> float:
    return math.sqrt(sys.float_info.max / (4.0 * size))


def _check_matrix(wide: pd.DataFrame, dv: str, within: str, source: str | None,
                  n_dropped: int) -> None:
    """n >= 2, k >= 2, some variance, squares representable, non-zero error variance, no
    degenerate pair. Every tolerance is relative to the data's own scale."""
    n, k = wide.shape
    if k < 2:
        raise UserError(
            f"column '{within}' (--within) {_where(source)} has {k} level(s); a repeated-measures "
            "analysis needs at least two conditions per subject."
        )
    if n < 2:
        extra = f" after dropping {n_dropped} incomplete subject(s)" if n_dropped else ""
        raise UserError(
            f"only {n} complete subject(s) remain {_where(source)}{extra}; the analysis of "
            f"'{dv}' needs at least two subjects with a value in every condition."
        )
    y = wide.to_numpy(float)
    big = float(np.max(np.abs(y)))
    if big == 0.0 or float(np.ptp(y)) <= 1e-12 * big:
        raise UserError(
            f"every value of '{dv}' (--dv) {_where(source)} is {y.flat[0]:g} (to 12 significant "
            "digits); there is no variance to analyse, check that the right column was exported."
        )
    if big > _huge(y.size):
        raise UserError(
            f"values of '{dv}' (--dv) {_where(source)} reach {big:.3g}, so their sums of squares "
            f"overflow double precision; rescale the column (e.g. divide it by 1e{int(math.log10(big)) - 3}) "
            "and rerun."
        )
    z = (y - y.mean()) / big  # |z| <= 2: scale-free from here on
    spread = float(np.max(np.abs(z))) * big
    if spread < _TINY:
        raise UserError(
            f"the values of '{dv}' (--dv) {_where(source)} differ by at most {spread:.3g}, so "
            "their squares underflow double precision; rescale the column (e.g. multiply it by "
            f"1e{-int(math.log10(spread)) - 3}) and rerun."
        )
    resid = z - z.mean(axis=1, keepdims=True) - z.mean(axis=0, keepdims=True)
    if float(np.sum(resid**2)) <= 1e-20 * float(np.sum(z**2)):
        raise UserError(
            f"the error (subject x condition) variance of '{dv}' {_where(source)} is zero, so F "
            "is undefined; every subject shows exactly the same condition effect, check the export."
        )
    for i, j in combinations(range(k), 2):
        d = z[:, i] - z[:, j]
        if np.ptp(d) <= 1e-12:
            same = abs(d[0]) <= 1e-12
            what = "identical values" if same else f"a constant difference ({d[0] * big:g})"
            raise UserError(
                f"conditions '{wide.columns[i]}' and '{wide.columns[j]}' of '{within}' "
                f"{_where(source)} have {what} for every subject, so their paired test and the "
                f"error variance of '{dv}' are degenerate; check the export or remove one condition."
            )


def prepare(df: pd.DataFrame, dv: str, within: str, subject: str,
            order: list[str] | None = None, aggregation: str | None = None,
            missing: str = "drop", source: str | None = None) -> Prepared:
    """Validate a tidy table and turn it into a complete subjects x conditions matrix."""
    if aggregation not in AGGREGATIONS:
        raise UserError(f"aggregation must be one of none, mean; got {aggregation!r}.")
    if missing not in MISSING_POLICIES:
        raise UserError(f"missing must be one of drop, error; got {missing!r}.")
    _check_columns(df, {"dv": dv, "within": within, "subject": subject}, source)
    _check_labels(df, subject, "subject", source)
    _check_labels(df, within, "within", source)
    data = pd.DataFrame({
        subject: df[subject].astype(str).str.strip(),
        within: df[within].astype(str).str.strip(),
        dv: _numeric_dv(df, dv, source),
    })
    levels = list(dict.fromkeys(data[within]))
    conds = _resolve_order(levels, order, within, source)
    cells, n_nan = _to_cells(data, dv, within, subject, aggregation, source)
    subjects = list(dict.fromkeys(data[subject]))
    wide = cells.pivot(index=subject, columns=within, values=dv).reindex(
        index=subjects, columns=conds)
    wide, dropped = _complete_cases(wide, missing, within, subject, source)
    _check_matrix(wide, dv, within, source, len(dropped))
    prep = Prepared(wide=wide, dv=dv, within=within, subject=subject, source=source,
                    n_rows=len(df), aggregation=aggregation, n_nan_rows_ignored=n_nan,
                    dropped_subjects=dropped)
    _add_notes(prep)
    return prep


def _add_notes(prep: Prepared) -> None:
    """Human-readable notes on every explicit handling that changed the data."""
    if prep.aggregation:
        prep.notes.append(
            f"Several rows per subject x condition were averaged (--aggregate {prep.aggregation})"
            + (f"; {prep.n_nan_rows_ignored} empty/NaN row(s) were ignored." if
               prep.n_nan_rows_ignored else ".")
        )
    if prep.dropped_subjects:
        prep.notes.append(
            f"{len(prep.dropped_subjects)} subject(s) with a missing condition were dropped "
            f"(complete cases): {', '.join(prep.dropped_subjects)}."
        )
    if prep.n < prep.k:
        prep.notes.append(
            f"Fewer subjects ({prep.n}) than conditions ({prep.k}): Mauchly's test is not "
            "possible; the Greenhouse-Geisser corrected test is reported."
        )


# --------------------------------------------------------------------------- computation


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
    """Chi-square, df and p of Mauchly's W with the second-order term of R's `mauchly.test`.

    `nu` is the error df (n - 1) and `p` the number of orthonormal contrasts (k - 1). Like R
    (and unlike Anderson 2003, who writes 3p), the linear term of the correction uses the
    number of conditions k = p + 1; the difference is in the fourth decimal of p at most.
    """
    rho = 1 - (2 * p * p + p + 2) / (6 * p * nu)
    w2 = (p + 2) * (p - 1) * (p - 2) * (2 * p**3 + 6 * p * p + 3 * (p + 1) + 2) / (
        288 * (nu * p * rho) ** 2)
    chi2 = -nu * rho * math.log(w)
    dof = p * (p + 1) // 2 - 1
    pr1, pr2 = float(sps.chi2.sf(chi2, dof)), float(sps.chi2.sf(chi2, dof + 4))
    return chi2, dof, min(1.0, max(0.0, pr1 + w2 * (pr2 - pr1)))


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
    """All pairwise paired t-tests (a - b, in condition order) with adjusted p and d_z."""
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
    return [Comparison(*r[:11], p_adj=pa, cohen_dz=r[11], significant=bool(pa < alpha))
            for r, pa in zip(rows, p_adj, strict=True)]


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
        res = sps.wilcoxon(y[:, i], y[:, j], zero_method="wilcox", alternative="two-sided")
        ranks = sps.rankdata(np.abs(nz))
        r_plus, r_minus = float(ranks[nz > 0].sum()), float(ranks[nz < 0].sum())
        rbc = (r_plus - r_minus) / (r_plus + r_minus)
        rows.append([str(wide.columns[i]), str(wide.columns[j]), int(nz.size),
                     int(d.size - nz.size), float(res.statistic), float(res.pvalue), rbc])
    p_adj = adjust_p([r[5] for r in rows], padjust)
    return [WilcoxonComparison(*r[:6], p_adj=pa, rank_biserial=r[6],
                               significant=bool(pa < alpha))
            for r, pa in zip(rows, p_adj, strict=True)]


def analyze_prepared(prep: Prepared, padjust: str = "bonf", alpha: float = 0.05) -> RMAnalysis:
    """Run every test on an already validated matrix."""
    adjust_p([], padjust)
    if not 0.0 < alpha < 1.0:
        raise UserError(f"--alpha must lie strictly between 0 and 1, got {alpha:g}.")
    aov = rm_anova(prep.wide)
    sph = sphericity(prep.wide, aov, alpha)
    use_gg = (not sph.testable) or bool(sph.violated)
    return RMAnalysis(prepared=prep, descriptives=descriptives(prep.wide), anova=aov,
                      sphericity=sph, correction="greenhouse-geisser" if use_gg else "none",
                      padjust=padjust, alpha=alpha, posthoc=paired_tests(prep.wide, padjust, alpha),
                      friedman=friedman(prep.wide, padjust, alpha))


def analyze(df: pd.DataFrame, dv: str, within: str, subject: str,
            order: list[str] | None = None, padjust: str = "bonf", alpha: float = 0.05,
            aggregation: str | None = None, missing: str = "drop",
            source: str | None = None) -> RMAnalysis:
    """Validate a tidy table, then run the whole one-way repeated-measures analysis."""
    prep = prepare(df, dv, within, subject, order=order, aggregation=aggregation,
                   missing=missing, source=source)
    return analyze_prepared(prep, padjust=padjust, alpha=alpha)


def read_csv(path: str) -> pd.DataFrame:
    """Read a tidy CSV as strings (so that the dv check sees the raw text)."""
    p = Path(path)
    if p.is_dir():
        raise UserError(f"{path} is a folder, not a CSV file; pass the path of a tidy CSV "
                        "(for a recordings folder: its results.csv).")
    try:
        return pd.read_csv(p, dtype=str, keep_default_na=False, na_values=["", "NA", "NaN",
                                                                           "nan"])
    except FileNotFoundError as err:
        raise UserError(f"file {path} does not exist; pass the path of a tidy CSV.") from err
    except UnicodeDecodeError as err:
        raise UserError(f"file {path} is not UTF-8 text (byte {err.start}: {err.reason}); "
                        "export it as a UTF-8 CSV.") from err
    except (pd.errors.ParserError, pd.errors.EmptyDataError) as err:
        reason = " ".join(str(err).split())
        raise UserError(f"file {path} is not a readable CSV ({reason}); export it as CSV.") from err
    except OSError as err:
        raise UserError(f"file {path} cannot be read ({err.strerror}); check the path and its "
                        "permissions.") from err
