"""A short fake session recording for the recording, streaming and viewer tests: real task steps,
Dirichlet beliefs for every method (no models)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from study.recording.layout import BELIEFS
from study.recording.writer import SessionRecording, dialog_entry
from study.tasks import make_task
from study.tasks.snapshot import scene_snapshot

METHODS = ("leapt_transformer", "leapt_gru", "baseline_s", "baseline_d")
TASKS = ("fetch_tool", "table_assembly")
STEPS = 3  # per episode: the reset step and two robot queries
PROPS = {"study": "test", "participant": "P01", "protocol_checksum": "sha256:0", "code_version": "0.1.0",
         "seeds": {"participant": 7, "fetch_tool": 0, "table_assembly": 1}}


def write_session(path: Path, seed: int = 0, forever: bool = False) -> dict[str, list[int]]:
    """A short fake session: real task steps, Dirichlet beliefs for every method.

    Returns, per task, the global steps it occupied. With `forever`, loops (for the kill test).
    """
    rng = np.random.default_rng(seed)
    occupied: dict[str, list[int]] = {}
    clock = 0.0
    with SessionRecording(path, PROPS, METHODS, TASKS) as rec:
        while True:
            for name in TASKS:
                task = make_task(name)
                step = task.reset(seed=seed)
                for k in range(STEPS):
                    dialog = None
                    if k > 0:
                        query = task.vocab.queries[1 + (k - 1) % (len(task.vocab.queries) - 1)]
                        step = task.step("idle", query)
                        dialog = dialog_entry(task.vocab.query_text[query], task.vocab.answer_label[step.message],
                                              float(rng.uniform(0.5, 3.0)))
                    n = len(step.truth.classes)
                    methods = {m: {"robot_belief": rng.dirichlet(np.ones(n)), "human_belief": rng.dirichlet(np.ones(n)),
                                   "human_views": rng.integers(0, 256, (5, 64, 64, 3), dtype=np.uint8)}
                               for m in METHODS}
                    kl = {ms: {m: float(rng.gamma(1.0)) for m in METHODS} for ms in BELIEFS}
                    clock += float(rng.uniform(0.5, 3.0))
                    g = rec.log_step(name, 0, step, scene_snapshot(task), methods, kl, dialog, session_time=clock)
                    occupied.setdefault(name, []).append(g)
                task.close()
            if not forever:
                return occupied
            rec.flush()
            Path(str(path) + ".ready").touch()  # tells the killer that data reached the file
