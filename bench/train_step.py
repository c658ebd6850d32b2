"""Milliseconds per training step for each method (and d_chi), side by side, fp32 vs bf16.

The last column is the ratio bf16 / fp32 measured in the same run; the header says whether this
CPU computes bf16 natively (`leapt.nets.native_bf16`), i.e. which of the two training uses.

    .venv/bin/python bench/train_step.py [--task fetch_tool] [--batch 16] [--steps 8]
    .venv/bin/python bench/train_step.py --task table_assembly --batches 8 16 [--threads 2]

`--batches A B` instead times each method at batch A and at batch B in the training's precision
and prints ms per step, ms per episode and the per-episode ratio B / A (what a preset's batch
size costs for the same episodes seen).

Uses data/<task> when present, otherwise a synthetic dataset of the same layout. One thread unless
--threads says otherwise.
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
    ap.add_argument("--batches", type=int, nargs=2, metavar=("A", "B"), help="compare two batch sizes instead")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    ds, src = dataset(args.task, args.T)
    if args.batches:
        compare_batches(ds, src, args.task, args.batches, args.steps, args.threads)
        return
    batch = to_batch(ds, np.arange(min(args.batch, ds.episodes)))
    cfg = model_config(args.task)
    print(f"data {src}: batch {batch['robot_image'].shape[0]} x T{ds.T}, {args.threads} thread(s), median of {args.steps} steps")
    print(f"native bf16 on this CPU: {native_bf16()} (training uses {'bf16' if native_bf16() else 'fp32'})")
    print(f"{'method':20s} {'params':>9s} {'fp32 ms':>9s} {'bf16 ms':>9s} {'bf16/fp32':>9s}")
    for m in (*METHODS, "perspective"):
        torch.manual_seed(0)
        mod = build_module(m, ds.specs, cfg).train()
        n = sum(p.numel() for p in mod.parameters())
        f32 = time_steps(mod, batch, args.steps, False)
        b16 = time_steps(mod, batch, args.steps, True)
        print(f"{m:20s} {n:9d} {f32:9.1f} {b16:9.1f} {b16 / f32:9.2f}")


def compare_batches(ds, src: str, task: str, sizes: list[int], steps: int, threads: int) -> None:
    """ms per step and per episode of every method at two batch sizes, measured in the same run."""
    bf16 = native_bf16()
    a, b = sizes
    print(f"data {src}: T{ds.T}, {threads} thread(s), {'bf16' if bf16 else 'fp32'}, median of {steps} steps")
    print(f"{'method':20s} {f'ms/step {a}':>11s} {f'ms/step {b}':>11s} {f'ms/ep {a}':>9s} {f'ms/ep {b}':>9s} "
          f"{'per-ep ratio':>12s}")
    for m in (*METHODS, "perspective"):
        per_step = []
        for size in sizes:
            torch.manual_seed(0)
            mod = build_module(m, ds.specs, model_config(task)).train()
            per_step.append(time_steps(mod, to_batch(ds, np.arange(min(size, ds.episodes))), steps, bf16))
        ep_a, ep_b = per_step[0] / a, per_step[1] / b
        print(f"{m:20s} {per_step[0]:11.1f} {per_step[1]:11.1f} {ep_a:9.1f} {ep_b:9.1f} {ep_b / ep_a:12.2f}")


if __name__ == "__main__":
    main()
