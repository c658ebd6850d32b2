"""The result types of the repeated-measures analysis (SPEC §7) and their JSON form.

`Prepared` is the validated subjects x conditions matrix (`study.analysis.tables.prepare`);
`RMAnalysis` bundles every test (`study.analysis.stats.analyze`) and `RMAnalysis.to_dict` gives
the stable JSON keys of docs/STATS.md under schema `SCHEMA`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import pandas as pd

SCHEMA = "leapt-study.analysis.stats/1"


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
    bf10: float | None  # JZS Bayes factor (study.analysis.bayes); None where it exceeds a double
    log10_bf10: float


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
