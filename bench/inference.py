"""Latency of one live step for all four methods together, N particles (SPEC §8: <= 50 ms at N=32).

    .venv/bin/python bench/inference.py [--task fetch_tool] [--n 32] [--models models/pilot]

Measures, per step and summed over the four methods: (a) ``observe`` (the robot's belief
particles), (b) ``observe`` with belief perspective-taking (human streams: decode y-hat, d_chi,
human inference) plus ``sample_world`` and ``predict_human_view``. The shipped models (or
``--models DIR``, also a raw checkpoints/ folder) are used when present (the latency does not depend on the weights). One thread; the PT mode is timed in
fp32 and with bf16 autocast. The last row is the baseline measured in the same run: the bf16 step
with Baseline-D's single latent decoded, rendered and tracked N times, as before `LiveBelief`
computed one copy for a deterministic model; timings here move 2x between runs, the ratio is the
figure. The "copies" row is the step with the image conversions and activations as they were before
they ran in place (the same values, more allocations).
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

from leapt.dataset_io import load_dataset  # noqa: E402
from leapt.live import LiveBelief  # noqa: E402
from leapt.models import METHODS  # noqa: E402
from leapt.train import build_module  # noqa: E402
from study.tasks import model_config  # noqa: E402


def dataset(task: str):
    path = Path("data") / task
    if path.exists():
        return load_dataset(path), str(path)
    from synthetic import make_dataset

    return make_dataset(episodes=8, T=5, seed=0), "synthetic"


def _copying_conversions():
    """Patch in the conversions as they were before this round's in-place ones (the baseline of
    the "copies" row): a fresh tensor per operation, SiLU not in place. Returns an undo function."""
    import leapt.models.base as base
    import leapt.nets as nets
    import leapt.perspective as perspective

    def to_input(img):
        return img.float().div(255.0).sub(0.5).permute(0, 3, 1, 2).contiguous(memory_format=torch.channels_last)

    def to_image(x):
        return ((x.float() + 0.5).clamp(0, 1) * 255).round().to(torch.uint8).permute(0, 2, 3, 1).contiguous()

    saved = (nets.image_to_input, nets.run_stack, base.output_to_image, perspective.output_to_image)
    nets.image_to_input, nets.run_stack = to_input, lambda stack, x: stack(x)
    base.output_to_image = perspective.output_to_image = to_image

    def undo():
        nets.image_to_input, nets.run_stack, base.output_to_image, perspective.output_to_image = saved
    return undo


def load(task: str, method: str, models: Path, specs):
    from study.models import shipped
    from study.models.store import load_module

    if (models / task / f"{method}.pt").exists() or shipped.sidecar_path(models, task, method).exists():
        return load_module(task, method, None, models)[0]
    torch.manual_seed(0)
    return build_module(method, specs, model_config(task)).eval()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="fetch_tool")
    ap.add_argument("--n", type=int, default=32)
    ap.add_argument("--episodes", type=int, default=6)
    ap.add_argument("--models", "--ckpt", dest="models", default="models/pilot",
                    help="models folder: shipped (default models/pilot) or a raw checkpoints/ folder")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (the CPU has 2 cores, shared)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    ds, src = dataset(args.task)
    ckpt = Path(args.models)
    pt = load(args.task, "perspective", ckpt, ds.specs)
    models = {m: load(args.task, m, ckpt, ds.specs) for m in METHODS}
    T = ds.T
    results = {}
    modes = ("observe", "observe+PT", "observe+PT bf16", "PT bf16, D x N", "PT bf16, copies")
    for mode in modes:
        undo = _copying_conversions() if mode == "PT bf16, copies" else None
        per = {m: [] for m in METHODS}
        total = []
        for e in range(args.episodes):
            lives = {m: LiveBelief(models[m], pt, n=args.n, seed=e, track_human=mode != "observe", bf16="bf16" in mode) for m in METHODS}
            if mode == "PT bf16, D x N":  # the baseline: Baseline-D's one latent computed N times, as before
                lives["baseline_d"].m = args.n
                lives["baseline_d"].reset()
            for t in range(T):
                step = {k: v[e, t] for k, v in ds.arrays.items()}
                t_all = time.perf_counter()
                for m, live in lives.items():
                    t0 = time.perf_counter()
                    live.observe(step)
                    if mode != "observe":
                        live.sample_world()
                        live.predict_human_view(step["human_pose"])
                    per[m].append(time.perf_counter() - t0)
                total.append(time.perf_counter() - t_all)
        results[mode] = (per, total)
        if undo is not None:
            undo()
    print(f"data {src}, N={args.n} particles, {args.episodes} episodes x T{T}, {args.threads} thread(s); median ms per step")
    print(f"{'mode':16s} " + " ".join(f"{m:>18s}" for m in METHODS) + f" {'all four':>10s} {'p90 all':>8s}")
    for mode, (per, total) in results.items():
        row = " ".join(f"{1000 * np.median(per[m][1:]):18.1f}" for m in METHODS)
        print(f"{mode:16s} {row} {1000 * np.median(total[1:]):10.1f} {1000 * np.percentile(total[1:], 90):8.1f}")
    new, old = np.median(results["observe+PT bf16"][1][1:]), np.median(results["PT bf16, D x N"][1][1:])
    print(f"ratio, the session step (observe+PT bf16) / the same with Baseline-D computed N times, "
          f"same run: {new / old:.2f} (target <= 50 ms on a quiet machine)")
    copies = np.median(results["PT bf16, copies"][1][1:])
    print(f"ratio, the session step / the same with copying image conversions and SiLU (before the "
          f"in-place ones), same run: {new / copies:.2f}")


if __name__ == "__main__":
    main()
