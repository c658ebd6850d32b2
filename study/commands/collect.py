"""`leapt-study collect`: random-action datasets for training."""

from __future__ import annotations

import argparse

from study.errors import UserError
from study.tasks import TASK_NAMES


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("collect", help="collect a random-action dataset from the robot's side",
                       description="Roll out random robot actions in a MuJoCo task and save the "
                       "frames, poses, dialogue and ground-truth beliefs (compressed, with a manifest).")
    p.add_argument("--task", required=True, choices=TASK_NAMES, help="which task")
    p.add_argument("--episodes", type=int, default=None,
                   help="number of episodes (default: the paper's size: fetch_tool 100, table_assembly 300, false_belief 30)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--out", default=None, help="output folder (default data/<task>)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from study.collect import collect_dataset

    if args.episodes is not None and args.episodes <= 0:
        raise UserError(f"--episodes must be a positive number of episodes, got {args.episodes}")
    out = collect_dataset(args.task, args.episodes, args.seed, args.out)
    print(f"wrote {out}")
    return 0
