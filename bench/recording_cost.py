"""What Rerun logging costs per session step (SPEC §8: "Rerun costs <= 15% of the session").

Runs a pilot-sized participant (both study tasks x 4 episodes, honest answers, four methods with
N=32 sampled human views each) and times, per step: the task itself (MuJoCo step + render), the
scene snapshot, and `SessionRecording.log_step`; `close()` (final flush + footer) is spread over
the steps. Method beliefs are synthetic (the truth mixed with Dirichlet noise): inference is timed
by bench/inference.py, not here.

    .venv/bin/python bench/recording_cost.py [--episodes 4] [--out /tmp/cost.rrd]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from study.recording.layout import BELIEFS  # noqa: E402
from study.recording.writer import SessionRecording, dialog_entry  # noqa: E402
from study.tasks import make_task  # noqa: E402
from study.tasks.snapshot import scene_snapshot  # noqa: E402

METHODS = ("leapt_transformer", "leapt_gru", "baseline_s", "baseline_d")
TASKS = ("fetch_tool", "table_assembly")


def demo_session(path: Path, episodes: int = 1, particles: int = 32, seed: int = 0) -> dict[str, float]:
    """Write a plausible session to `path`; returns seconds spent in task, snapshot, logging, close.

    Sampled human views are real renders of the human seat in other episodes of the same task,
    so the mosaics look like what a method's particles would imagine.
    """
    rng = np.random.default_rng(seed)
    spent = {"task": 0.0, "snapshot": 0.0, "log_step": 0.0, "close": 0.0, "steps": 0}
    props = {"study": "bench", "participant": "P01", "protocol_checksum": "sha256:bench",
             "code_version": "bench", "seeds": {"participant": seed}}
    rec = SessionRecording(path, props, METHODS, TASKS)
    clock = 0.0
    for name in TASKS:
        task, alt = make_task(name), make_task(name)
        pool = np.stack([alt.reset(seed=1000 + s).images["human"] for s in range(particles)])
        alt.close()
        queries = [q for q in task.vocab.queries if q != "none"] or ["none"]
        for ep in range(episodes):
            t0 = time.perf_counter()
            step = task.reset(seed=seed * 100 + ep)
            spent["task"] += time.perf_counter() - t0
            for k in range(task.T):
                dialog = None
                if k > 0:
                    query = queries[int(rng.integers(len(queries)))] if rng.random() < 0.7 else "none"
                    action = task.robot_actions[int(rng.integers(len(task.robot_actions)))]
                    t0 = time.perf_counter()
                    step = task.step(action, query)
                    spent["task"] += time.perf_counter() - t0
                    if query != "none":
                        dialog = dialog_entry(task.vocab.query_text[query], task.vocab.answer_label[step.message],
                                              float(rng.uniform(0.8, 4.0)))
                truth = step.truth
                methods = {}
                for i, m in enumerate(METHODS):
                    w = 0.4 + 0.15 * i  # later methods are noisier, so the charts differ
                    k_ = len(truth.classes)
                    methods[m] = {
                        "robot_belief": (1 - w) * truth.robot_belief + w * rng.dirichlet(np.ones(k_)),
                        "human_belief": (1 - w) * truth.human_belief + w * rng.dirichlet(np.ones(k_)),
                        "human_views": pool[rng.permutation(particles)],
                    }
                kl = {ms: {m: float(np.sum(getattr(truth, ms) * np.log((getattr(truth, ms) + 1e-6)
                                                                      / (methods[m][ms] + 1e-6))))
                           for m in METHODS} for ms in BELIEFS}
                clock += float(rng.uniform(1.0, 4.0))
                t0 = time.perf_counter()
                snap = scene_snapshot(task)
                t1 = time.perf_counter()
                rec.log_step(name, ep, step, snap, methods, kl, dialog, session_time=clock)
                t2 = time.perf_counter()
                spent["snapshot"] += t1 - t0
                spent["log_step"] += t2 - t1
                spent["steps"] += 1
        task.close()
    t0 = time.perf_counter()
    rec.close()
    spent["close"] = time.perf_counter() - t0
    return spent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=4, help="episodes per task (the pilot: 4)")
    ap.add_argument("--out", type=Path, default=None, help="where to write the .rrd (default: a temp dir)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = args.out or Path(tmp) / "cost.rrd"
        s = demo_session(path, episodes=args.episodes)
        size = path.stat().st_size
    n = s["steps"]
    rerun_s = s["snapshot"] + s["log_step"] + s["close"]
    print(f"steps: {n} ({len(TASKS)} tasks x {args.episodes} episodes)")
    print(f"task step + render : {1e3 * s['task'] / n:7.2f} ms/step")
    print(f"scene snapshot     : {1e3 * s['snapshot'] / n:7.2f} ms/step")
    print(f"log_step           : {1e3 * s['log_step'] / n:7.2f} ms/step")
    print(f"close (flush)      : {1e3 * s['close'] / n:7.2f} ms/step amortised")
    print(f"recording total    : {1e3 * rerun_s / n:7.2f} ms/step; file {size / 2**20:.1f} MiB ({size / n / 1024:.0f} KiB/step)")
    print("compare with the session's per-step time (inference of all four methods, ~50 ms budget)")


if __name__ == "__main__":
    main()
