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

The steps live in their own modules: `study.analysis.tables` (reading and validating the
input), `study.analysis.anova` (omnibus test and sphericity), `study.analysis.posthoc`
(pairwise tests, p adjustment, Friedman) and `study.analysis.rm_results` (the result types and
their JSON keys).
"""

from __future__ import annotations

import pandas as pd

from study.analysis import cost
from study.analysis.anova import descriptives, rm_anova, sphericity
from study.analysis.posthoc import adjust_p, friedman, paired_tests
from study.analysis.rm_results import Prepared, RMAnalysis
from study.analysis.tables import prepare
from study.errors import UserError


def analyze_prepared(prep: Prepared, padjust: str = "bonf", alpha: float = 0.05) -> RMAnalysis:
    """Run every test on an already validated matrix."""
    adjust_p([], padjust)
    if not 0.0 < alpha < 1.0:
        raise UserError(f"--alpha must lie strictly between 0 and 1, got {alpha:g}.")
    cost.announce(f"{prep.n} subjects x {prep.k} conditions: {cost.pairs(prep.k):,} pairwise "
                  "comparisons (paired t, Wilcoxon, Bayes factor)", cost.rm_seconds(prep.n, prep.k))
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
            source: str | None = None, max_levels: int = cost.MAX_LEVELS) -> RMAnalysis:
    """Validate a tidy table, then run the whole one-way repeated-measures analysis; a within
    factor of more than `max_levels` levels is refused."""
    prep = prepare(df, dv, within, subject, order=order, aggregation=aggregation,
                   missing=missing, source=source, max_levels=max_levels)
    return analyze_prepared(prep, padjust=padjust, alpha=alpha)
