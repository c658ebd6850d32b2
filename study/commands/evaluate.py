"""`leapt-study evaluate`: the simulated-human evaluation of paper §IV (SPEC §5)."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `evaluate` sub-command."""
    from study.evaluate import METHODS, TASKS

    p = sub.add_parser("evaluate", help="score the methods on test episodes (robot belief, visual PT, belief PT)",
                       description="Run test episodes under the paper's test conditions, score every method's "
                       "samples with the task classifiers against the Bayes-rational truth (KL, N samples, "
                       "eps=1e-3), write results.csv, summary.md, meta.json and the figures results_*.png.")
    p.add_argument("--task", default="all", choices=[*TASKS, "all"], help="task to evaluate (default all)")
    p.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS),
                   help="methods to evaluate (default all four)")
    p.add_argument("--episodes", type=int, default=24, help="test episodes per task (default 24)")
    p.add_argument("--particles", type=int, default=100, help="samples N per measure (default 100)")
    p.add_argument("--seed", type=int, default=0, help="seeds the episodes and the methods' sampling")
    p.add_argument("--out", default="results/evaluate", help="output folder (default results/evaluate)")
    p.add_argument("--figures", default=None, help="folder for results_*.png (default: --out), e.g. docs/img")
    p.add_argument("--checkpoints", default="checkpoints", help="trained models and classifiers")
    p.add_argument("--no-progress", action="store_true", help="no tqdm bars")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the evaluation and print the summary table."""
    from study.errors import UserError
    from study.evaluate import TASKS, EvalConfig, evaluate

    if args.episodes < 1 or args.particles < 1:
        raise UserError("--episodes and --particles must be at least 1")
    tasks = TASKS if args.task == "all" else (args.task,)
    cfg = EvalConfig(tasks=tasks, methods=tuple(args.methods), episodes=args.episodes, particles=args.particles,
                     seed=args.seed, out=Path(args.out), figures=Path(args.figures) if args.figures else None,
                     checkpoints=Path(args.checkpoints), progress=not args.no_progress)
    res = evaluate(cfg)
    print(res["summary"].split("## Per step")[0])
    print(f"results: {res['csv']}\nfigures: " + ", ".join(str(p) for p in res["figures"]))
    return 0
