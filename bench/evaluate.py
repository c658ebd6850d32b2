"""Seconds per evaluated episode per method (N samples, 1 torch thread), and the world's share.

    .venv/bin/python bench/evaluate.py [--task all|fetch_tool|...] [--episodes 2] [--particles 100]

For each task, runs `study.evaluation.episode.evaluate_episode` on test episodes with the trained checkpoints
and prints, per method, the mean seconds of its part of an episode (observe with belief PT,
sample_world, predict_human_view, predict_human_belief, the three classifiers, the measures), and
the seconds spent playing the episode and replaying it under every hidden hypothesis.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from study.evaluation.episode import evaluate_episode  # noqa: E402
from study.evaluation.plans import episode_plan  # noqa: E402
from study.evaluation.run import (  # noqa: E402
    METHODS,
    TASKS,
    EvalConfig,
    live_methods,
    stored_classifiers,
)
from study.tasks import make_task  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="all", choices=[*TASKS, "all"])
    ap.add_argument("--episodes", type=int, default=2)
    ap.add_argument("--particles", type=int, default=100)
    ap.add_argument("--models", "--checkpoints", dest="checkpoints", default="models/pilot",
                    help="models folder: shipped (default models/pilot) or a raw checkpoints/ folder")
    args = ap.parse_args()
    torch.set_num_threads(1)
    tasks = TASKS if args.task == "all" else (args.task,)
    cfg = EvalConfig(tasks=tasks, particles=args.particles, checkpoints=Path(args.checkpoints), progress=False)
    print(f"seconds per evaluated episode, N = {args.particles}, 1 thread, mean of {args.episodes} episodes")
    print(f"{'task':16s} " + " ".join(f"{m:>18s}" for m in METHODS) + f" {'world + replays':>16s}")
    for name in tasks:
        task, scratch = make_task(name), make_task(name)
        methods = live_methods(cfg)(name, task)
        clfs = stored_classifiers(cfg)(name)
        per: dict[str, list[float]] = {m: [] for m in METHODS}
        world = []
        for e in range(args.episodes):
            t0 = time.perf_counter()
            res = evaluate_episode(task, scratch, episode_plan(name, e, 0), e, methods, clfs, args.particles, 0)
            total = time.perf_counter() - t0
            for m, s in res.seconds.items():
                per[m].append(s)
            world.append(total - sum(res.seconds.values()))
        task.close()
        scratch.close()
        print(f"{name:16s} " + " ".join(f"{np.mean(per[m]):18.2f}" for m in METHODS) + f" {np.mean(world):16.2f}")


if __name__ == "__main__":
    main()
