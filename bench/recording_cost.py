"""What Rerun logging costs per session step (SPEC §8: "Rerun costs <= 15% of the session"), and
the bytes of a pilot participant's recording in the current layout beside the layout before it.

Timing: a pilot-sized participant (both study tasks x 4 episodes, honest answers, four methods
with N=32 sampled human views each) and times, per step: the task itself (MuJoCo step + render),
the scene snapshot, and `SessionRecording.log_step`; `close()` (final flush + footer) is spread
over the steps. Method beliefs are synthetic (the truth mixed with Dirichlet noise): inference is
timed by bench/inference.py, not here.

Bytes: participant P01 of protocols/pilot.toml run live on the shipped models (models/pilot),
every step written twice in the same run: in the current layout and in the one before it
(`LegacyRecording`: raw images, each camera frame stored twice, at `/<task>/cameras/<cam>` and
`/<task>/world/cameras/<cam>/image`, chunks not compacted at close). The synthetic session is
measured both ways too.

    .venv/bin/python bench/recording_cost.py [--episodes 4] [--out /tmp/cost.rrd] [--no-live]
"""

from __future__ import annotations

import argparse
import os
import re
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

import rerun as rr  # noqa: E402

from study.recording.layout import BELIEFS  # noqa: E402
from study.recording.verify import read_entities  # noqa: E402
from study.recording.writer import SessionRecording, dialog_entry, mosaic  # noqa: E402
from study.tasks import make_task  # noqa: E402
from study.tasks.snapshot import scene_snapshot  # noqa: E402

METHODS = ("leapt_transformer", "leapt_gru", "baseline_s", "baseline_d")
TASKS = ("fetch_tool", "table_assembly")
PILOT = Path(__file__).resolve().parents[1] / "protocols" / "pilot.toml"


class LegacyRecording(SessionRecording):
    """The layout before this one, for the baseline: raw (unencoded) images, each camera frame
    logged twice (as its 2D view's image and again inside the 3D view's camera frustum), and the
    file left as the stream wrote it (one row per chunk), not compacted."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **{**kwargs, "compact": False})

    def _log_images(self, task: str, step: Any, methods: Any) -> None:
        p = f"/{task}"
        for cam in ("robot", "human", "world"):
            image = rr.Image(step.images[cam])
            self.rec.log(f"{p}/cameras/{cam}", image)
            self.rec.log(f"{p}/world/cameras/{cam}/image", image)
        for m, out in methods.items():
            if out.get("human_views") is not None:
                self.rec.log(f"{p}/methods/{m}/human_view", rr.Image(mosaic(out["human_views"], self.max_views)))


class TeeRecording(SessionRecording):
    """A participant's recording in the current layout that also writes every step, in the same
    run, to `<id>.legacy.rrd` in the layout before it."""

    def __init__(self, path: Any, *args: Any, **kwargs: Any) -> None:
        super().__init__(path, *args, **kwargs)
        self.legacy = LegacyRecording(Path(path).with_suffix(".legacy.rrd"), *args, **{**kwargs, "stream": None})

    def log_step(self, *args: Any, **kwargs: Any) -> int:
        self.legacy.log_step(*args, **kwargs)
        return super().log_step(*args, **kwargs)

    def close(self) -> None:
        self.legacy.close()
        super().close()


def demo_session(path: Path, episodes: int = 1, particles: int = 32, seed: int = 0,
                 recording: type[SessionRecording] = SessionRecording) -> dict[str, float]:
    """Write a plausible session to `path` (with the `recording` class); returns seconds spent in
    task, snapshot, logging, close.

    Sampled human views are real renders of the human seat in other episodes of the same task,
    so the mosaics look like what a method's particles would imagine.
    """
    rng = np.random.default_rng(seed)
    spent = {"task": 0.0, "snapshot": 0.0, "log_step": 0.0, "close": 0.0, "steps": 0}
    props = {"study": "bench", "participant": "P01", "protocol_checksum": "sha256:bench",
             "code_version": "bench", "seeds": {"participant": seed}}
    rec = recording(path, props, METHODS, TASKS)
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


def pilot_participant_bytes(folder: Path) -> tuple[int, int, int]:
    """Run P01 of the pilot protocol live (shipped models) with every step written in both layouts;
    (bytes now, bytes before, steps)."""
    from study.session import levels
    from study.session.runner import run_study

    protocol = folder / "pilot_p01.toml"
    text = PILOT.read_text(encoding="utf-8")
    first, *rest = re.split(r"(?m)^\[\[participants\]\]", text)
    protocol.write_text(first + "[[participants]]" + rest[0], encoding="utf-8")
    real, levels.SessionRecording = levels.SessionRecording, TeeRecording
    try:
        out = run_study(protocol, folder / "study", jobs=1, fresh=True, report=False)
    finally:
        levels.SessionRecording = real
    entities = read_entities(out / "P01.rrd")
    steps = sum(len(entities.get(f"/{t}/truth/robot_belief", ())) for t in TASKS)
    return (out / "P01.rrd").stat().st_size, (out / "P01.legacy.rrd").stat().st_size, steps


def _bytes_row(label: str, now: int, before: int, steps: int) -> None:
    print(f"{label:34s}: {now / 1e6:6.2f} MB now  vs {before / 1e6:6.2f} MB before"
          f" = {100 * now / before:4.1f} %; {now / steps / 1024:.0f} vs {before / steps / 1024:.0f} KiB/step")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=4, help="episodes per task (the pilot: 4)")
    ap.add_argument("--out", type=Path, default=None, help="where to write the .rrd (default: a temp dir)")
    ap.add_argument("--no-live", action="store_true", help="skip the live pilot participant (bytes of the synthetic session only)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = args.out or Path(tmp) / "cost.rrd"
        s = demo_session(path, episodes=args.episodes)
        size = path.stat().st_size
        old = demo_session(Path(tmp) / "legacy.rrd", episodes=args.episodes, recording=LegacyRecording)
        legacy = (Path(tmp) / "legacy.rrd").stat().st_size
        live = None if args.no_live else pilot_participant_bytes(Path(tmp))
    n = s["steps"]
    rerun_s = s["snapshot"] + s["log_step"] + s["close"]
    print(f"steps: {n} ({len(TASKS)} tasks x {args.episodes} episodes)")
    print(f"task step + render : {1e3 * s['task'] / n:7.2f} ms/step")
    print(f"scene snapshot     : {1e3 * s['snapshot'] / n:7.2f} ms/step")
    print(f"log_step           : {1e3 * s['log_step'] / n:7.2f} ms/step")
    print(f"close (flush)      : {1e3 * s['close'] / n:7.2f} ms/step amortised (with compaction)")
    print(f"recording total    : {1e3 * rerun_s / n:7.2f} ms/step; file {size / 2**20:.1f} MiB ({size / n / 1024:.0f} KiB/step)")
    print(f"  the layout before: log_step {1e3 * old['log_step'] / n:.2f} ms/step, close {1e3 * old['close'] / n:.2f} ms/step"
          " (same run)")
    print("compare with the session's per-step time (inference of all four methods, ~50 ms budget)")
    print("\nbytes per participant, the same steps written in both layouts in this run:")
    _bytes_row(f"synthetic session ({n} steps)", size, legacy, n)
    if live:
        _bytes_row(f"pilot participant P01 ({live[2]} steps, live)", *live)


if __name__ == "__main__":
    main()
