"""APA-style formatting of the repeated-measures results (7th edition conventions).

Statistics that cannot exceed 1 (p, eta squared, epsilon, Mauchly's W, Kendall's W, r) are
printed without a leading zero; F, t, d and means keep it. p below .001 prints as "p < .001".
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from study.analysis.rm_results import RMAnalysis

CONDITION_NAMES: dict[str, str] = {}
PADJUST_NAMES = {"bonf": "Bonferroni", "holm": "Holm"}  #: the p adjustments by name


def num(x: float, digits: int = 2) -> str:
    """A number with `digits` decimals ("-0.00" is printed as "0.00")."""
    s = f"{x:.{digits}f}"
    return s[1:] if s.startswith("-") and float(s) == 0 else s


def bounded(x: float, digits: int = 2) -> str:
    """A statistic bounded by 1 in absolute value, without the leading zero ('.22', '-.05')."""
    s = num(x, digits)
    if s.startswith("0."):
        return s[1:]
    if s.startswith("-0."):
        return "-" + s[2:]
    return s


def p_value(p: float) -> str:
    """'p = .043', 'p < .001' or 'p > .999'."""
    if p < 0.001:
        return "p < .001"
    if p >= 0.9995:
        return "p > .999"
    return f"p = {bounded(p, 3)}"


def p_cell(p: float) -> str:
    """A p-value for a table cell: '.043', '< .001'."""
    return p_value(p)[2:].replace("= ", "")


def df_value(d: float) -> str:
    """Integer df as '3', fractional (corrected) df with two decimals."""
    return str(int(round(d))) if abs(d - round(d)) < 1e-9 else num(d, 2)


#: (threshold, mark) of the significance stars, strictest first
STAR_LEVELS = ((0.001, "***"), (0.01, "**"), (0.05, "*"))


def stars(p: float) -> str:
    """Significance stars for brackets: *** < .001, ** < .01, * < .05, ns otherwise."""
    return next((mark for level, mark in STAR_LEVELS if p < level), "ns")


def star_note(which: str = "p") -> str:
    """The star levels as a note: '* p < .05, ** p < .01, *** p < .001' (`which` names the p)."""
    return ", ".join(f"{mark} {which} < {bounded(level, 3).rstrip('0')}"
                     for level, mark in reversed(STAR_LEVELS))


def omnibus_line(res: RMAnalysis) -> str:
    """'F(3, 33) = 3.03, p = .043, η²p = .22' (GG-corrected df and ε when needed)."""
    d1, d2 = res.reported_df
    line = (f"F({df_value(d1)}, {df_value(d2)}) = {num(res.anova.F)}, "
            f"{p_value(res.reported_p)}, η²p = {bounded(res.anova.eta2_partial)}")
    if res.correction == "greenhouse-geisser":
        line += f", ε = {bounded(res.sphericity.eps_gg)} (Greenhouse–Geisser)"
    return line


def sphericity_line(res: RMAnalysis) -> str:
    """Mauchly's test in words, or why it could not be run."""
    s = res.sphericity
    eps = (f"ε(GG) = {bounded(s.eps_gg, 3)}, ε(HF) = {bounded(s.eps_hf, 3)}")
    if not s.testable:
        return f"Mauchly's test not possible: {s.reason}; {eps}; Greenhouse–Geisser correction applied."
    if s.df == 0:
        return "Sphericity holds trivially with two conditions (ε = 1)."
    verdict = "violated" if s.violated else "not violated"
    return (f"Mauchly's test: W = {bounded(s.mauchly_w, 3)}, χ²({s.df}) = {num(s.chi2)}, "
            f"{p_value(s.p)} (sphericity {verdict}); {eps}.")


def friedman_line(res: RMAnalysis) -> str:
    """'χ²F(3) = 30.20, p < .001, W = .84' for the Friedman fallback."""
    f = res.friedman
    return f"χ²F({f.df}) = {num(f.chi2)}, {p_value(f.p)}, Kendall's W = {bounded(f.kendall_w)}"


def lines(res: RMAnalysis) -> dict[str, str]:
    """The APA sentences of a result, under the JSON output's `apa` keys (docs/STATS.md)."""
    return {"omnibus": omnibus_line(res), "sphericity": sphericity_line(res), "friedman": friedman_line(res)}


def display(label: str, names: dict[str, str] | None = None) -> str:
    """The display name of a condition label."""
    return (names or CONDITION_NAMES).get(label, label)


#: the reading of BF10 (Jeffreys 1961, in the words of Lee & Wagenmakers 2013): lower bound, label
EVIDENCE = ((100.0, "extreme"), (30.0, "very strong"), (10.0, "strong"), (3.0, "moderate"),
            (1.0, "anecdotal"))


def evidence(log10_bf: float) -> str:
    """The reading of a Bayes factor: "moderate for H1", "anecdotal for H0", ... (BF10 = 1
    exactly: "none either way")."""
    if log10_bf == 0.0:
        return "none either way"
    side, x = ("H1", log10_bf) if log10_bf > 0 else ("H0", -log10_bf)
    label = next(lbl for low, lbl in EVIDENCE if x >= math.log10(low))
    return f"{label} for {side}"


def bayes_factor(bf: float | None, log10_bf: float) -> str:
    """BF10 for a table: 2 decimals from .01 to 1,000, otherwise a power of ten ("8.5e+47")."""
    if bf is not None and 0.01 <= bf < 1000:
        return f"{bf:.2f}"
    e = math.floor(log10_bf)
    return f"{10 ** (log10_bf - e):.1f}e{e:+03d}"


def bayes_note(r: float = 0.707) -> str:
    """What BF10 is and how it reads, for a table's note."""
    return ("BF10 = JZS Bayes factor of the paired t-test (Cauchy prior on the standardised "
            f"difference, r = {r}; Rouder et al. 2009): how many times likelier the data are "
            "under a difference (H1) than under none (H0). Reading (Lee & Wagenmakers 2013): "
            "BF10 of 1–3 anecdotal, 3–10 moderate, 10–30 strong, 30–100 very strong and > 100 "
            "extreme evidence for H1; the same at 1/BF10 for H0 (1/3–1 anecdotal, 1/10–1/3 "
            "moderate, 1/30–1/10 strong, 1/100–1/30 very strong, < 1/100 extreme)")


POSTHOC_HEADERS = ["Comparison", "M diff", "95% CI", "t", "df", "p (unc.)", "p (adj.)", "d_z",
                   "BF10", "Evidence"]


def posthoc_rows(res: RMAnalysis, names: dict[str, str] | None = None,
                 graded: bool = False) -> list[list[str]]:
    """The paired t-test post-hoc table as strings, one row per pair; a significant adjusted p
    is marked " *", or with `graded` by its level (:func:`stars`)."""
    rows = []
    for c in res.posthoc:
        sig = (" " + (stars(c.p_adj) if graded else "*")) if c.significant else ""
        rows.append([
            f"{display(c.a, names)} – {display(c.b, names)}", num(c.mean_diff, 3),
            f"[{num(c.ci95_low, 3)}, {num(c.ci95_high, 3)}]", num(c.t), str(c.df),
            p_cell(c.p_unc), p_cell(c.p_adj) + sig, num(c.cohen_dz),
            bayes_factor(c.bf10, c.log10_bf10), evidence(c.log10_bf10),
        ])
    return rows


DESCRIPTIVE_HEADERS = ["Condition", "n", "M", "SD", "95% CI"]


def descriptive_rows(res: RMAnalysis, names: dict[str, str] | None = None) -> list[list[str]]:
    """n, M, SD and 95% CI per condition as strings."""
    return [[display(d.condition, names), str(d.n), num(d.mean, 3), num(d.sd, 3),
             f"[{num(d.ci95_low, 3)}, {num(d.ci95_high, 3)}]"] for d in res.descriptives]


WILCOXON_HEADERS = ["Comparison", "n (non-zero)", "W", "p (unc.)", "p (adj.)", "r_rb"]


def wilcoxon_rows(res: RMAnalysis, names: dict[str, str] | None = None) -> list[list[str]]:
    """The Wilcoxon post-hoc table as strings."""
    return [[f"{display(c.a, names)} – {display(c.b, names)}", str(c.n), num(c.W, 1),
             p_cell(c.p_unc), p_cell(c.p_adj) + (" *" if c.significant else ""),
             bounded(c.rank_biserial)] for c in res.friedman.posthoc]


def markdown_table(headers: list[str], rows: list[list[str]]) -> str:
    """A GitHub-flavoured markdown table."""
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def text_table(headers: list[str], rows: list[list[str]]) -> str:
    """A plain fixed-width table for the terminal."""
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h)
              for i, h in enumerate(headers)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    out = [fmt.format(*headers), "  ".join("-" * w for w in widths)]
    out += [fmt.format(*r) for r in rows]
    return "\n".join(out)

