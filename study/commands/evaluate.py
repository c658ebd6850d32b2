"""`leapt-study evaluate`: the simulated-human evaluation of paper §IV (SPEC §5)."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `evaluate` sub-command."""
    from leapt.config import METHODS
    from study.registry import TASKS_OR_ALL

    p = sub.add_parser("evaluate", help="score the methods on test episodes (robot belief, visual PT, belief PT)",
                       description="Run test episodes under the paper's test conditions, score every method's "
                       "samples with the task classifiers against the Bayes-rational truth (KL, N samples, "
                       "eps=1e-3), write results.csv, summary.md, meta.json and the figures results_*.png.")
    p.add_argument("--task", default="all", choices=TASKS_OR_ALL,
                   help="task to evaluate (default all: every registered task, the project's three)")
    p.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS),
                   help="methods to evaluate (default all four)")
    p.add_argument("--episodes", type=int, default=24, help="test episodes per task (default 24)")
    p.add_argument("--particles", type=int, default=100, help="samples N per measure (default 100)")
    p.add_argument("--seed", type=int, default=0, help="seeds the episodes and the methods' sampling")
    p.add_argument("--out", default="results/evaluate", help="output folder (default results/evaluate)")
    p.add_argument("--figures", default=None, help="folder for results_*.png (default: --out), e.g. docs/img")
    p.add_argument("--models", "--checkpoints", dest="models", default="models/pilot", metavar="DIR",
                   help="trained models and classifiers: a shipped folder (default models/pilot) or a raw "
                   "training folder such as checkpoints")
    p.add_argument("--world-models", default=None, metavar="DIR",
                   help="take the methods' world models from DIR instead (either format, e.g. one training "
                   "seed's checkpoints/seeds/s1); d_chi and the classifiers still come from --models")
    p.add_argument("--human-inputs", choices=["task", "dialogue", "silent", "shared"], default="task",
                   help="what the belief-PT human streams are fed besides the rendered views: the task's rule "
                   "(default: e.g. no robot action seen while away, and the dialogue where the task's "
                   "measurement chose it), that rule with the dialogue, without it (silent), or every robot "
                   "input (shared)")
    p.add_argument("--no-progress", action="store_true", help="no tqdm bars")
    p.add_argument("--force", action="store_true",
                   help="overwrite results.csv, summary.md, meta.json or results_*.png that no evaluate wrote")
    p.set_defaults(func=run)


FIGURES = ("results_kl.png", "results_false_belief.png", "results_pca.png", "results_samples.png")


def check_outputs(out: Path, figures: Path | None, force: bool = False) -> None:
    """Refuse, before any work, an --out/--figures that is a file, or files there that no earlier
    `evaluate` wrote: results.csv (by its header), meta.json (by its fields) and, when that
    meta.json is ours, summary.md and the figures it lists."""
    import json

    from study.evaluation.run import FIELDS
    from study.outputs import check_output_dir, check_output_file

    check_output_dir(out, "--out")
    if figures is not None:
        check_output_dir(figures, "--figures")
    listed: set[Path] = set()
    meta_ours = False
    try:
        meta = json.loads((out / "meta.json").read_text(encoding="utf-8"))
        meta_ours = isinstance(meta, dict) and {"tasks", "methods", "particles", "eps"} <= set(meta)
        if meta_ours and isinstance(meta.get("figures"), list):
            listed = {Path(str(f)).resolve() for f in meta["figures"]}
    except (OSError, ValueError):
        pass
    try:
        with open(out / "results.csv", encoding="utf-8") as f:
            csv_ours = f.readline().rstrip("\r\n") == ",".join(FIELDS)
    except (OSError, ValueError):
        csv_ours = False
    for name, ours in (("results.csv", csv_ours), ("meta.json", meta_ours), ("summary.md", meta_ours)):
        check_output_file(out / name, "--out", force=force, ours=ours, create_parent=True)
    for name in FIGURES:
        path = (figures or out) / name
        check_output_file(path, "--figures" if figures is not None else "--out", force=force,
                          ours=path.resolve() in listed, create_parent=True)


def run(args: argparse.Namespace) -> int:
    """Run the evaluation and print the summary table."""
    from study.errors import UserError
    from study.evaluation.run import EvalConfig, evaluate
    from study.registry import task_choice

    if args.episodes < 1 or args.particles < 1:
        raise UserError("--episodes and --particles must be at least 1")
    check_outputs(Path(args.out), Path(args.figures) if args.figures else None, args.force)
    tasks = task_choice(args.task)
    cfg = EvalConfig(tasks=tasks, methods=tuple(args.methods), episodes=args.episodes, particles=args.particles,
                     seed=args.seed, out=Path(args.out), figures=Path(args.figures) if args.figures else None,
                     checkpoints=Path(args.models), progress=not args.no_progress,
                     human_inputs=args.human_inputs,
                     world_models=Path(args.world_models) if args.world_models else None)
    res = evaluate(cfg)
    print(res["summary"].split("## Per step")[0])
    print(f"results: {res['csv']}\nfigures: " + ", ".join(str(p) for p in res["figures"]))
    return 0
