"""Rendering speed: frames/s per camera at 64x64 and the cost of one full task step.

    .venv/bin/python bench/render.py [--frames 500]

SPEC §8: each camera >= 0.8 x a bare MuJoCo render of the same model and size measured in the same
run (`mujoco.Renderer`, default scene options; absolute frame rates move 2x on this shared CPU,
the ratio is the figure), and >= 1000 frames/s on a quiet machine.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from study.tasks import CAMERAS, TASK_NAMES, make_task  # noqa: E402


def frames_per_second(task, camera: str, n: int) -> float:
    task.render(camera)  # warm-up: first frame compiles shaders
    t0 = time.perf_counter()
    for _ in range(n):
        task.render(camera)
    return n / (time.perf_counter() - t0)


def bare_fps(task, n: int) -> float:
    """A plain `mujoco.Renderer` of the task's model at the task's size, robot camera: the baseline."""
    renderer = mujoco.Renderer(task.model, task.size, task.size)
    try:
        renderer.update_scene(task.data, camera="robot")
        renderer.render()
        t0 = time.perf_counter()
        for _ in range(n):
            renderer.update_scene(task.data, camera="robot")
            renderer.render()
        return n / (time.perf_counter() - t0)
    finally:
        renderer.close()


def step_ms(task, n: int) -> float:
    rng = np.random.default_rng(0)
    task.reset(0, **task.collection_options(rng))
    t0 = time.perf_counter()
    for i in range(n):
        if i % (task.T - 1) == 0:
            task.reset(i, **task.collection_options(rng))
        task.step(*task.random_action(rng))
    return (time.perf_counter() - t0) / n * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=500, help="frames per camera (default 500)")
    ap.add_argument("--steps", type=int, default=200, help="task steps timed (default 200)")
    args = ap.parse_args()
    print(f"{'task':16s}" + "".join(f"{c + ' fps':>12s}" for c in CAMERAS)
          + f"{'bare fps':>10s}{'min ratio':>10s}{'seg128 fps':>12s}{'step ms':>10s}")
    for name in TASK_NAMES:
        task = make_task(name)
        task.reset(0)
        fps = [frames_per_second(task, c, args.frames) for c in CAMERAS]
        bare = bare_fps(task, args.frames)
        task.segmentation("robot")
        t0 = time.perf_counter()
        for _ in range(args.frames):
            task.segmentation("robot")
        seg = args.frames / (time.perf_counter() - t0)
        ms = step_ms(task, args.steps)
        print(f"{name:16s}" + "".join(f"{f:12.0f}" for f in fps) + f"{bare:10.0f}{min(fps) / bare:10.2f}"
              + f"{seg:12.0f}{ms:10.2f}")
        task.close()
    print("step = 3 RGB frames at 64x64 + 2 segmentation renders at 128x128 (visibility) + beliefs")
    print("min ratio = slowest camera / bare mujoco.Renderer of the same model at 64x64 (target >= 0.8)")


if __name__ == "__main__":
    main()
