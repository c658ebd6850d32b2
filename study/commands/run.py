"""`leapt-study run`: run (or resume) a whole study from a protocol file."""

from __future__ import annotations

import argparse
import os


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run a study protocol: every participant, recordings, results, report",
                       description="Run every participant of a protocol (trains missing models first), "
                       "write one Rerun recording per participant, the tidy results table and the report. "
                       "Re-running resumes: finished participants are skipped.")
    p.add_argument("protocol", help="protocol TOML file, e.g. protocols/pilot.toml")
    p.add_argument("--out", default=None, help="recordings folder (default recordings/<study id>)")
    p.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                   help="participants run in parallel processes (default: 2 or the CPU count if smaller)")
    p.add_argument("--fresh", action="store_true", help="discard an earlier session in the folder and start over")
    p.add_argument("--no-report", action="store_true", help="do not write the report at the end")
    p.add_argument("--seed", type=int, default=None,
                   help="override the protocol's study.seed, which seeds the methods' sampling "
                   "(participants keep their own seeds; key logs are bound to theirs)")
    p.add_argument("--checkpoints", default="checkpoints",
                   help="folder of trained models (default checkpoints; data/ beside it)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from study.errors import UserError
    from study.session import run_study

    if args.jobs < 1:
        raise UserError(f"--jobs must be at least 1, got {args.jobs}")
    run_study(args.protocol, args.out, jobs=args.jobs, fresh=args.fresh, report=not args.no_report,
              seed=args.seed, checkpoints=args.checkpoints)
    return 0
