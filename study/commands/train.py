"""`leapt-study train`: train the world models and the perspective-taking model of one task."""

from __future__ import annotations

import argparse
from pathlib import Path

from leapt import methods
from study.errors import UserError
from study.registry import TASKS

METHOD_CHOICES = methods.Names(lambda: ("all", *methods.TRAINABLE))


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "train",
        help="train world models (and d_chi) on a collected dataset",
        description="Train the LEAPT models, the baselines and the visual perspective-taking model d_chi "
        "on whole-episode batches with held-out validation episodes. Checkpoints go to "
        "<out>/<method>.pt and a run resumes from its last checkpoint.",
    )
    p.add_argument("--task", required=True, help=f"which task ({', '.join(TASKS)})")
    p.add_argument("--method", default="all", choices=METHOD_CHOICES,
                   help="which model to train; 'all' = the four methods and d_chi (default all)")
    p.add_argument("--preset", default="pilot", choices=("pilot", "paper"),
                   help="pilot: the README demo (~10 min per task on 2 cores); paper: the paper's epochs (default pilot)")
    p.add_argument("--data", default=None, help="dataset folder (default data/<task>; collected first if missing)")
    p.add_argument("--out", default=None, help="checkpoint folder (default checkpoints/<task>)")
    p.add_argument("--seed", type=int, default=None,
                   help="random seed for initialisation, batching and the split (default: the preset's seed "
                   "per method, 0 for most; the split then uses 0)")
    p.add_argument("--epochs", type=int, default=None, help="override the preset's number of epochs (for quick tries)")
    p.add_argument("--classifiers", default=None, metavar="DIR",
                   help="the task's evaluation classifiers, read by the check table and the LEAPT re-seed rule "
                   "(default: <out>/../classifiers, i.e. checkpoints/classifiers)")
    p.add_argument("--no-resume", action="store_true", help="start from scratch even if a checkpoint exists")
    p.add_argument("--threads", type=int, default=1,
                   help="torch CPU threads (default 1: on a shared 2-core CPU two threads ran 13x slower)")
    p.set_defaults(func=run, interrupted=interrupted)


def interrupted(args: argparse.Namespace) -> str:
    """What Ctrl-C keeps: the checkpoints saved every few epochs, from which a run resumes."""
    out = args.out or f"checkpoints/{args.task}"
    again = "run the same command again without --no-resume" if args.no_resume else "run the same command again"
    return f"interrupted: the checkpoints saved so far are kept in {out}; {again} to resume from them"


def run(args: argparse.Namespace) -> int:
    import torch

    from leapt.models import METHODS
    from study.trained.training import run_checks, train_task_models

    if args.epochs is not None and args.epochs <= 0:
        raise UserError(f"--epochs must be positive, got {args.epochs}")
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.task not in TASKS:
        raise UserError(f"--task {args.task!r} is not a task; use one of {', '.join(TASKS)}")
    data = Path(args.data) if args.data else Path("data") / args.task
    out = Path(args.out) if args.out else Path("checkpoints") / args.task
    methods = [*METHODS, "perspective"] if args.method == "all" else [args.method]
    classifiers = Path(args.classifiers) if args.classifiers else None
    if classifiers is not None and not classifiers.is_dir():
        raise UserError(f"--classifiers {classifiers}: no such folder; give the folder that holds "
                        f"{args.task}_world.pt (e.g. checkpoints/classifiers)")
    check_out(out, methods)
    # An explicit --data must exist; the default folder is collected when missing.
    ds = train_task_models(args.task, methods, args.preset, data, out, seed=args.seed, epochs=args.epochs,
                           resume=not args.no_resume, collect_if_missing=args.data is None, classifiers=classifiers)
    # ends with the check table (codebook purity, posterior reconstructions, held-out loss)
    run_checks(args.task, methods, data, out, classifiers=classifiers, ds=ds)
    return 0


def check_out(out: Path, methods: list[str]) -> None:
    """Refuse, before any work, an --out that is a file, or a `<method>.pt` / `checks.json` there
    that `leapt-study train` did not write (with or without --no-resume, which would overwrite it)."""
    import json

    from leapt.train import CheckpointError, read_checkpoint
    from study.outputs import check_output_dir

    check_output_dir(out, "--out")
    for m in methods:
        path = out / f"{m}.pt"
        if path.is_dir():
            raise UserError(f"--out {out}: {path} is a folder; move it away or pass another --out")
        if path.exists():
            try:
                read_checkpoint(path)
            except CheckpointError as err:  # names the file and says to delete it; nothing is changed
                raise UserError(str(err)) from None
    checks = out / "checks.json"
    if checks.exists():
        try:
            data = json.loads(checks.read_text(encoding="utf-8"))
            ours = isinstance(data, dict) and all(isinstance(v, dict) and "method" in v for v in data.values())
        except (OSError, ValueError):
            ours = False
        if not ours:
            raise UserError(f"{checks} exists and was not written by `leapt-study train`; nothing was changed; "
                            "move it away or pass another --out")
