"""`leapt-study report DIR`: report.md and a self-contained report.html from a recordings folder."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from study.commands import PADJUST_CHOICES


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `report` sub-command."""
    p = subparsers.add_parser(
        "report",
        help="write report.md and report.html for a recordings folder",
        description="Per task: design and counterbalancing, participants, descriptives, the "
        "APA omnibus line, sphericity, post-hocs, box plots with paired points and brackets, "
        "and per-step KL curves (bootstrap CIs, never below 0); numbered tables and figures, "
        "figures as SVG and 300-dpi PNG in DIR/figures. Reads DIR/session.json and "
        "DIR/results.csv; links the .rrd files.",
    )
    p.add_argument("dir", metavar="DIR", help="recordings folder (session.json, results.csv)")
    p.add_argument("--out", help="output folder (default: DIR)")
    p.add_argument("--padjust", choices=PADJUST_CHOICES, default="bonf",
                   help="p adjustment for the post-hocs (default: bonf)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Write the report and print where it went (and any recording it links that is missing)."""
    from study.analysis.report import write_report
    from study.analysis.report_load import load_session, recording_problems

    md, page = write_report(args.dir, args.out, args.padjust)
    print(f"wrote {md}\nwrote {page}")
    for problem in recording_problems(load_session(Path(args.dir)), Path(args.dir)):
        print(f"warning: recording {problem}; the report links it anyway", file=sys.stderr)
    return 0
