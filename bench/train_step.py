"""Milliseconds per training step for each method (and d_chi), side by side, fp32 vs bf16.

The last column is the ratio bf16 / fp32 measured in the same run; the header says whether this
CPU computes bf16 natively (`leapt.nets.native_bf16`), i.e. which of the two training uses.

    .venv/bin/python bench/train_step.py [--task fetch_tool] [--batch 16] [--steps 8]

Uses data/<task> when present, otherwise a synthetic dataset of the same layout. One thread.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from leapt.data import to_batch  # noqa: E402
from leapt.dataset_io import load_dataset  # noqa: E402
from leapt.models import METHODS  # noqa: E402
from leapt.nets import native_bf16  # noqa: E402
from leapt.train import build_module  # noqa: E402
from study.tasks import model_config  # noqa: E402


def dataset(task: str, T: int):
    path = Path("data") / task
    if path.exists():
        return load_dataset(path), str(path)
    from synthetic import make_dataset

    return make_dataset(episodes=32, T=T, seed=0), "synthetic"


def time_steps(module, batch, steps: int, bf16: bool) -> float:
    opt = torch.optim.Adam(module.parameters(), 3e-4)
    times = []
    for _ in range(steps + 2):
        t0 = time.perf_counter()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            loss, _ = module.loss(batch)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(module.parameters(), 100.0)
        opt.step()
        times.append(time.perf_counter() - t0)
    return 1000 * float(np.median(times[2:]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="fetch_tool")
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--T", type=int, default=5, help="episode length for synthetic data")
    ap.add_argument("--steps", type=int, default=8)
    args = ap.parse_args()
    torch.set_num_threads(1)
    ds, src = dataset(args.task, args.T)
    batch = to_batch(ds, np.arange(min(args.batch, ds.episodes)))
    cfg = model_config(args.task)
    print(f"data {src}: batch {batch['robot_image'].shape[0]} x T{ds.T}, 1 thread, median of {args.steps} steps")
    print(f"native bf16 on this CPU: {native_bf16()} (training uses {'bf16' if native_bf16() else 'fp32'})")
    print(f"{'method':20s} {'params':>9s} {'fp32 ms':>9s} {'bf16 ms':>9s} {'bf16/fp32':>9s}")
    for m in (*METHODS, "perspective"):
        torch.manual_seed(0)
        mod = build_module(m, ds.specs, cfg).train()
        n = sum(p.numel() for p in mod.parameters())
        f32 = time_steps(mod, batch, args.steps, False)
        b16 = time_steps(mod, batch, args.steps, True)
        print(f"{m:20s} {n:9d} {f32:9.1f} {b16:9.1f} {b16 / f32:9.2f}")


if __name__ == "__main__":
    main()
