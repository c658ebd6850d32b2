"""Wall time to train each method (and d_chi) with the ``pilot`` preset; estimate for ``paper``.

    .venv/bin/python bench/train_time.py --task fetch_tool            # trains into a temp folder
    .venv/bin/python bench/train_time.py --task fetch_tool --from checkpoints/fetch_tool
                                                                      # read the times recorded there

Trains one method at a time (never two at once), one thread. The paper estimate scales the
measured seconds per step by the paper preset's number of steps (same batch size and data).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402

from leapt.data import split_episodes  # noqa: E402
from leapt.dataset_io import load_dataset  # noqa: E402
from leapt.models import METHODS  # noqa: E402
from leapt.train import read_checkpoint, train  # noqa: E402
from study.tasks import model_config, train_preset  # noqa: E402


def steps_for(preset, n_train: int, method: str) -> int:
    per_epoch = -(-n_train // preset.for_method(method).batch_size)
    return per_epoch * (preset.pt_epochs if method == "perspective" else preset.epochs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="fetch_tool")
    ap.add_argument("--data", default=None)
    ap.add_argument("--from", dest="src", default=None, help="read wall times from these checkpoints instead of training")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.set_num_threads(1)
    pilot, paper = train_preset(args.task, "pilot"), train_preset(args.task, "paper")
    ds = load_dataset(args.data or f"data/{args.task}")
    paper_train = paper.episodes - max(1, round(paper.episodes * paper.val_fraction))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for m in (*METHODS, "perspective"):
            if args.src:
                ck = read_checkpoint(Path(args.src) / f"{m}.pt", task=args.task, method=m)
                wall, steps = ck["history"][-1].get("wall_s", float("nan")), ck["step"]
            else:
                tr, va = split_episodes(ds.episodes, pilot.val_fraction, args.seed)
                epochs = pilot.pt_epochs if m == "perspective" else pilot.epochs
                t0 = time.perf_counter()
                res = train(m, ds, tr, va, model_config(args.task), pilot, Path(tmp) / f"{m}.pt", seed=args.seed, epochs=epochs)
                wall, steps = time.perf_counter() - t0, res["step"]
            est = wall / steps * steps_for(paper, paper_train, m)
            rows.append((m, steps, wall, est))
            print(f"{m:20s} pilot {steps:5d} steps {wall:7.0f} s   paper (est.) {steps_for(paper, paper_train, m):6d} steps {est / 60:7.1f} min", flush=True)
    total, total_paper = sum(r[2] for r in rows), sum(r[3] for r in rows)
    print(f"{'all':20s} pilot {total / 60:.1f} min (target <= 15 min, the science issue)   paper (est.) {total_paper / 60:.0f} min on this CPU")


if __name__ == "__main__":
    main()
