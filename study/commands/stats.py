"""`leapt-study stats FILE.csv`: one-way repeated-measures analysis of any tidy CSV."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from study.commands import PADJUST_CHOICES
from study.errors import UserError
from study.outputs import atomic_write, check_output_file

if TYPE_CHECKING:
    from study.analysis.rm_results import RMAnalysis


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `stats` sub-command."""
    p = subparsers.add_parser(
        "stats",
        help="repeated-measures ANOVA, sphericity, post-hocs and Friedman on a tidy CSV",
        description="One-way repeated-measures ANOVA (AnovaRM) with sums of squares, partial "
        "and generalised eta squared, Mauchly's test, GG/HF corrections, paired t-test "
        "post-hocs with Cohen's d_z and 95%% CIs, and the Friedman/Wilcoxon fallback. "
        "JSON keys are documented in docs/STATS.md.",
    )
    p.add_argument("file", metavar="FILE.csv", help="tidy CSV, one row per subject x condition")
    p.add_argument("--dv", required=True, help="column holding the dependent variable")
    p.add_argument("--within", required=True, help="column holding the condition label")
    p.add_argument("--subject", required=True, help="column holding the subject id")
    p.add_argument("--padjust", choices=PADJUST_CHOICES, default="bonf",
                   help="p adjustment for the post-hocs (default: bonf)")
    p.add_argument("--alpha", type=float, default=0.05, help="significance level (default .05)")
    p.add_argument("--order", help="comma-separated condition order (default: first seen)")
    p.add_argument("--aggregate", choices=["mean"], default=None,
                   help="average several rows per subject x condition (default: refuse them)")
    p.add_argument("--missing", choices=["drop", "error"], default="drop",
                   help="subjects with a missing condition: drop and report (default) or refuse")
    p.add_argument("--max-levels", type=int, default=None, metavar="N",
                   help="allow a within factor of up to N levels (default 50; its N(N-1)/2 "
                   "post-hocs grow fast)")
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.add_argument("--out", help="write the output to this file instead of standard output "
                   "(an existing file only if an earlier `stats` wrote it, or with --force)")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out file")
    p.set_defaults(func=run)


def render_text(res: RMAnalysis) -> str:
    """The analysis as readable plain-text tables."""
    from study.analysis import apa

    prep = res.prepared
    parts = [
        f"{prep.source or 'input'}: {prep.dv} by {prep.within} "
        f"({prep.n} subjects x {prep.k} conditions)",
        *(f"note: {n}" for n in prep.notes),
        "", "Descriptives", apa.text_table(apa.DESCRIPTIVE_HEADERS, apa.descriptive_rows(res)),
        "", "Repeated-measures ANOVA",
        f"  SS effect = {res.anova.ss_effect:.6g}, SS error = {res.anova.ss_error:.6g}, "
        f"SS subjects = {res.anova.ss_subjects:.6g}",
        f"  partial eta^2 = {res.anova.eta2_partial:.4f}, "
        f"generalised eta^2 = {res.anova.eta2_generalised:.4f}",
        f"  uncorrected: F({apa.df_value(res.anova.df1)}, {apa.df_value(res.anova.df2)}) = "
        f"{res.anova.F:.4f}, p = {res.anova.p:.6g}",
        f"  {apa.sphericity_line(res)}",
        f"  GG: p = {res.sphericity.p_gg:.6g}; HF: p = {res.sphericity.p_hf:.6g}",
        f"  APA: {apa.omnibus_line(res)}",
        "", f"Post-hoc paired t-tests ({res.padjust}-adjusted, alpha = {res.alpha:g})",
        apa.text_table(apa.POSTHOC_HEADERS, apa.posthoc_rows(res)),
        "", f"Friedman: {apa.friedman_line(res)}",
        apa.text_table(apa.WILCOXON_HEADERS, apa.wilcoxon_rows(res)),
    ]
    return "\n".join(parts) + "\n"


def _earlier_output(path: Path) -> bool:
    """True when `path` holds what an earlier `leapt-study stats` wrote (JSON or text)."""
    from study.analysis.rm_results import SCHEMA

    try:
        if path.stat().st_size > 50_000_000:
            return False
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return False
    if text.lstrip().startswith("{"):
        try:
            return json.loads(text).get("schema") == SCHEMA
        except (ValueError, AttributeError):
            return False
    return "\nRepeated-measures ANOVA\n" in text and "\nFriedman: " in text


def run(args: argparse.Namespace) -> int:
    """Read, validate, analyse, print."""
    from study.analysis import apa
    from study.analysis.cost import MAX_LEVELS
    from study.analysis.tables import prepare, read_csv

    if args.out:
        out = Path(args.out)
        if out.exists() and Path(args.file).exists() and out.resolve() == Path(args.file).resolve():
            raise UserError(f"--out {out} is the input file; choose another path for the output")
        check_output_file(out, "--out", force=args.force, ours=out.is_file() and _earlier_output(out))
    df = read_csv(args.file)
    order = [o.strip() for o in args.order.split(",")] if args.order else None
    prep = prepare(df, args.dv, args.within, args.subject, order=order, aggregation=args.aggregate,
                   missing=args.missing, source=args.file,
                   max_levels=MAX_LEVELS if args.max_levels is None else args.max_levels)
    from study.analysis.stats import analyze_prepared  # SciPy: only once the input is accepted

    res = analyze_prepared(prep, padjust=args.padjust, alpha=args.alpha)
    text = (json.dumps({**res.to_dict(), "apa": apa.lines(res)}, indent=2, allow_nan=False, ensure_ascii=False) + "\n"
            if args.json else render_text(res))
    if args.out:
        atomic_write(args.out, text)
    else:
        sys.stdout.write(text)
    return 0
