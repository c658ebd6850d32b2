"""`leapt-study collect`: random-action datasets for training."""

from __future__ import annotations

import argparse
from pathlib import Path

from study.errors import UserError
from study.outputs import check_output_dir
from study.registry import TASKS
from study.session.protocol.checks import MAX_SEED


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `collect` sub-command."""
    p = sub.add_parser("collect", help="collect a random-action dataset from the robot's side",
                       description="Roll out random robot actions in a MuJoCo task and save the "
                       "frames, poses, dialogue and ground-truth beliefs (compressed, with a manifest).")
    p.add_argument("--task", required=True, choices=TASKS, help="which task")
    p.add_argument("--episodes", type=int, default=None,
                   help="number of episodes (default: the size of the task's pilot preset)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--out", default=None, help="output folder (default data/<task>)")
    p.set_defaults(func=run)


MAX_EPISODES = 100_000


def check_out(out: Path) -> None:
    """`--out` must be a folder (or not exist yet); files in it are replaced only if they are an
    earlier dataset (a manifest.json that `collect` wrote)."""
    import json

    from leapt.dataset_io import ARRAYS_FILE, MANIFEST_FILE

    check_output_dir(out, "--out")
    manifest = out / MANIFEST_FILE
    ours = False
    if manifest.is_file():
        try:
            ours = "format_version" in json.loads(manifest.read_text(encoding="utf-8"))
        except (OSError, ValueError, TypeError):
            ours = False
    for name in (MANIFEST_FILE, ARRAYS_FILE):
        if (out / name).exists() and not ours:
            raise UserError(f"--out {out}: {out / name} exists and is not a dataset `collect` wrote; "
                            "choose another --out folder (nothing was changed)")


def run(args: argparse.Namespace) -> int:
    """Collect the dataset and print where it went."""
    from study.collect import collect_dataset

    if args.episodes is not None and not 1 <= args.episodes <= MAX_EPISODES:
        raise UserError(f"--episodes must be within 1..{MAX_EPISODES}, got {args.episodes}")
    if not 0 <= args.seed <= MAX_SEED:
        raise UserError(f"--seed must be within 0..{MAX_SEED}, got {args.seed}")
    check_out(Path(args.out) if args.out else Path("data") / args.task)
    out = collect_dataset(args.task, args.episodes, args.seed, args.out)
    print(f"wrote {out}")
    return 0
