"""Train one method of one task with model-config overrides, for one-change-at-a-time experiments.

    .venv/bin/python tools/try_config.py --task table_assembly --method leapt_gru --out /tmp/exp \
        --set entropy_bonus=10 confidence_bonus=10 [--epochs 40] [--data DIR] [--threads 2]

Copies checkpoints/<task>/perspective.pt into --out (so tools/sample_sheets.py can read --out),
then prints the last training metrics. The split, seed and the method's batch
(``TrainPreset.for_method``) are the pilot's; ``--data`` trains on another collected dataset.
"""

from __future__ import annotations

import argparse
import ast
import shutil
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402

from leapt.data import split_episodes  # noqa: E402
from leapt.dataset_io import load_dataset  # noqa: E402
from leapt.train import train  # noqa: E402
from study.tasks import model_config, train_preset  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", required=True)
    ap.add_argument("--method", default="leapt_gru")
    ap.add_argument("--out", required=True)
    ap.add_argument("--set", nargs="*", default=[], help="ModelConfig field=value overrides")
    ap.add_argument("--epochs", type=int, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--data", default=None, help="dataset folder (default data/<task>)")
    ap.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    cfg = model_config(args.task)
    cfg = replace(cfg, **{k: ast.literal_eval(v) for k, v in (s.split("=", 1) for s in args.set)})
    pilot = train_preset(args.task, "pilot").for_method(args.method)  # its batch, as `train` uses
    ds = load_dataset(args.data or f"data/{args.task}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    shutil.copy(Path("checkpoints") / args.task / "perspective.pt", out / "perspective.pt")
    tr, va = split_episodes(ds.episodes, pilot.val_fraction, args.seed)
    t0 = time.perf_counter()
    res = train(args.method, ds, tr, va, cfg, pilot, out / f"{args.method}.pt", seed=args.seed, epochs=args.epochs or pilot.epochs)
    print(f"{args.method} {res['step']} steps {time.perf_counter() - t0:.0f} s; overrides {args.set}")
    print({k: v for k, v in res.items() if k not in ("history",)})


if __name__ == "__main__":
    main()
