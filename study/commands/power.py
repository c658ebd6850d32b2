"""`leapt-study power DIR`: the power of new studies of several sizes, simulated from the mixed
model of a finished study (study.analysis.power, docs/STATS.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from study.commands import PADJUST_CHOICES
from study.errors import UserError

DEFAULT_SIZES = (4, 8, 12, 16, 24, 32)
MAX_PARTICIPANTS = 100_000
MAX_SIMULATIONS = 1_000_000


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `power` sub-command."""
    p = subparsers.add_parser(
        "power",
        help="power of new studies of each size, simulated from a finished study's mixed model",
        description="Fits the mixed model of every task of a finished study (DIR/session.json, "
        "DIR/results.csv) and simulates new studies of each size from it (a parametric bootstrap, "
        "as simr); each simulated study is analysed as the report does (RM-ANOVA, paired post-hocs). "
        "Prints the power of the omnibus test and of every pair with 95%% Wilson intervals and writes "
        "the table (CSV) and a power-curve figure (SVG and PNG).",
    )
    p.add_argument("dir", metavar="DIR", help="a finished study's recordings folder")
    p.add_argument("--participants", type=int, nargs="+", default=list(DEFAULT_SIZES), metavar="N",
                   help=f"the study sizes to simulate (default: {' '.join(map(str, DEFAULT_SIZES))})")
    p.add_argument("--simulations", type=int, default=500, metavar="S",
                   help="simulated studies per size (default 500)")
    p.add_argument("--seed", type=int, default=0, help="seed of the simulations (default 0)")
    p.add_argument("--alpha", type=float, default=0.05, help="significance level (default .05)")
    p.add_argument("--padjust", choices=PADJUST_CHOICES, default="bonf",
                   help="p adjustment of the pairs (default: bonf)")
    p.add_argument("--out", metavar="FILE.csv",
                   help="the table's CSV (default: DIR/power.csv); the figure is written beside it "
                   "as FILE.svg and FILE.png")
    p.add_argument("--force", action="store_true", help="overwrite files that `power` did not write")
    p.set_defaults(func=run)


def _check(args: argparse.Namespace) -> list[int]:
    """The sizes, simulations and alpha, or one sentence naming the option and the fix."""
    sizes = sorted(set(args.participants))
    if any(n < 2 or n > MAX_PARTICIPANTS for n in sizes):
        raise UserError(f"--participants must lie between 2 and {MAX_PARTICIPANTS:,} (a paired test needs "
                        f"two participants), got {' '.join(map(str, args.participants))}.")
    if not 10 <= args.simulations <= MAX_SIMULATIONS:
        raise UserError(f"--simulations must lie between 10 and {MAX_SIMULATIONS:,}, got {args.simulations}.")
    if not 0.0 < args.alpha < 1.0:
        raise UserError(f"--alpha must lie strictly between 0 and 1, got {args.alpha:g}.")
    if not 0 <= args.seed < 2**63:
        raise UserError(f"--seed must be a non-negative integer below 2^63, got {args.seed}.")
    return sizes


def _targets(args: argparse.Namespace) -> tuple[Path, Path, Path]:
    """The CSV and the figure's SVG and PNG, each checked before any work."""
    from study.analysis.power_study import ours
    from study.outputs import check_output_file

    folder = Path(args.dir)
    if not folder.is_dir():
        raise UserError(f"{folder} is not a folder; pass the recordings folder of a finished study.")
    table = Path(args.out) if args.out else folder / "power.csv"
    if table.suffix != ".csv":
        raise UserError(f"--out {table} must end in .csv (the figure goes beside it as .svg and .png).")
    paths = (table, table.with_suffix(".svg"), table.with_suffix(".png"))
    for path in paths:
        check_output_file(path, "--out", force=args.force, ours=path.is_file() and ours(path))
    return paths


def run(args: argparse.Namespace) -> int:
    """Fit, simulate, print the table, write the CSV and the figure."""
    sizes = _check(args)
    table, svg, png = _targets(args)
    from tqdm import tqdm

    from study.analysis.power_study import csv_text, figure, study_power, text_table
    from study.outputs import atomic_write

    folder = Path(args.dir)
    with tqdm(desc="power: sizes simulated", unit="size", file=sys.stderr) as bar:
        results = study_power(folder, sizes, args.simulations, args.seed, args.alpha, args.padjust,
                              bar=bar)
    sys.stdout.write(text_table(results, args.alpha, args.padjust))
    files = figure(results)
    atomic_write(table, csv_text(results))
    atomic_write(svg, files.svg)
    atomic_write(png, files.png)
    print(f"wrote {table}\nwrote {svg}\nwrote {png}")
    return 0
