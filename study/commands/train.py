"""`leapt-study train`: train the world models and the perspective-taking model of one task."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from study.errors import UserError

METHOD_CHOICES = ("all", "leapt_transformer", "leapt_gru", "baseline_s", "baseline_d", "perspective")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "train",
        help="train world models (and d_chi) on a collected dataset",
        description="Train the LEAPT models, the baselines and the visual perspective-taking model d_chi "
        "on whole-episode batches with held-out validation episodes. Checkpoints go to "
        "<out>/<method>.pt and a run resumes from its last checkpoint.",
    )
    p.add_argument("--task", required=True, choices=("fetch_tool", "table_assembly", "false_belief"), help="which task")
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
    p.add_argument("--no-resume", action="store_true", help="start from scratch even if a checkpoint exists")
    p.add_argument("--threads", type=int, default=1,
                   help="torch CPU threads (default 1: on a shared 2-core CPU two threads ran 13x slower)")
    p.set_defaults(func=run)


def _bar(total: int, desc: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, dynamic_ncols=True, leave=True)


def run(args: argparse.Namespace) -> int:
    import torch

    from leapt.data import split_episodes
    from leapt.dataset_io import DatasetError, load_dataset
    from leapt.models import METHODS
    from leapt.presets import model_config, train_preset, train_seed
    from leapt.train import CheckpointError, train

    if args.epochs is not None and args.epochs <= 0:
        raise UserError(f"--epochs must be positive, got {args.epochs}")
    if args.threads:
        torch.set_num_threads(args.threads)
    preset = train_preset(args.task, args.preset)
    data = Path(args.data) if args.data else Path("data") / args.task
    if not data.exists():
        if args.data:
            raise UserError(f"{data}: no such dataset folder; collect one with `leapt-study collect --task {args.task} --out {data}`")
        print(f"no dataset at {data}: collecting {preset.episodes} episodes of {args.task} first")
        from study.collect import collect_dataset

        collect_dataset(args.task, preset.episodes, args.seed or 0, data)
    try:
        ds = load_dataset(data)
    except DatasetError as err:
        raise UserError(str(err)) from None
    if ds.manifest.get("task") != args.task:
        raise UserError(f"{data}: dataset is for task {ds.manifest.get('task')!r}, not {args.task!r}; pass --data for the right one")
    out = Path(args.out) if args.out else Path("checkpoints") / args.task
    methods = [*METHODS, "perspective"] if args.method == "all" else [args.method]
    tr, va = split_episodes(ds.episodes, preset.val_fraction, 0 if args.seed is None else args.seed)
    cfg = model_config(args.task)
    print(f"{args.task}: {len(tr)} training / {len(va)} held-out episodes of T={ds.T}, preset {args.preset}")
    for m in methods:
        epochs = args.epochs if args.epochs is not None else (preset.pt_epochs if m == "perspective" else preset.epochs)
        t0 = time.perf_counter()
        try:
            res = train(m, ds, tr, va, cfg, preset, out / f"{m}.pt", seed=train_seed(args.task, m) if args.seed is None else args.seed, resume=not args.no_resume, epochs=epochs, progress=_bar)
        except (DatasetError, CheckpointError) as err:
            raise UserError(str(err)) from None
        val = res["history"][-1]["val"] if res.get("history") else {}
        shown = ", ".join(f"{k} {v:.3g}" for k, v in val.items())
        done = "already trained" if res.get("skipped") else f"trained in {time.perf_counter() - t0:.0f} s"
        print(f"{m}: {res['step']} steps, {done} -> {out / (m + '.pt')} (held-out: {shown})")
    return 0
