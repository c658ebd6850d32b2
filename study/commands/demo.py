"""`leapt-study demo`: the README's main job on a fresh machine."""

from __future__ import annotations

import argparse
from pathlib import Path

from study.tasks import TASK_NAMES


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="the README's main job: preview every task world",
                       description="Render one scripted episode of every task to a contact sheet "
                       "(robot, human and world cameras with the ground truth beside them).")
    p.add_argument("--out", default="recordings/demo", help="output folder (default recordings/demo)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from study.preview import write_preview

    out = Path(args.out)
    for task in TASK_NAMES:
        print(f"wrote {write_preview(task, out / f'preview_{task}.png', args.seed)}")
    return 0
