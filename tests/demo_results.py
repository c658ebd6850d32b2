"""A seeded demo recordings folder for the report's tests and the report screenshot
(tools/report_screenshot.py).

Test-only data (it lived in the report module once): balanced, with a true method effect,
empty `.rrd` placeholders (the report only links them).
"""

from __future__ import annotations

import json
import math
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pandas as pd

from study.analysis.report import METHODS
from study.analysis.report_load import COLUMNS

TASKS = ("fetch_tool", "table_assembly")  # the two study tasks


def write_demo_results(folder: str | Path, seed: int = 0, n_participants: int = 12,
                       episodes: int = 2, steps: int = 10) -> Path:
    """Write a seeded, balanced demo recordings folder with a true method effect.

    The `.rrd` files are empty placeholders (the report only links them).
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    level = {"leapt_transformer": 0.30, "leapt_gru": 0.36, "baseline_s": 0.46, "baseline_d": 0.56}
    participants, rows = [], []
    for i in range(n_participants):
        pid = f"P{i + 1:02d}"
        order = list(TASKS) if i % 2 == 0 else list(TASKS[::-1])
        participants.append({"id": pid, "kind": "scripted" if i % 3 else "replay",
                             "task_order": order, "seed": int(seed * 1000 + i),
                             "recording": f"{pid}.rrd"})
        (folder / f"{pid}.rrd").write_bytes(b"")
        skill = rng.normal(0, 0.08)
        for task in TASKS:
            for m in METHODS:
                cell = rng.normal(0, 0.07)
                for ep in range(episodes):
                    for step in range(steps):
                        decay = 1.0 + 1.5 * math.exp(-step / 3.0)
                        h = level[m] * decay + skill + cell + rng.normal(0, 0.06)
                        r = 0.5 * level[m] * decay + rng.normal(0, 0.04)
                        for meas, v in (("human_belief_kl", h), ("robot_belief_kl", r)):
                            rows.append(("demo", pid, task, m, ep, step, meas, max(v, 0.0)))
    pd.DataFrame(rows, columns=list(COLUMNS)).to_csv(folder / "results.csv", index=False)
    session = {"study": "demo", "protocol_file": "protocols/demo.yaml",
               "protocol_sha256": "0" * 64, "code_version": "demo", "tasks": list(TASKS),
               "methods": list(METHODS), "episodes_per_task": episodes,
               "dv": "human_belief_kl", "participants": participants,
               "created": datetime(2025, 1, 1, tzinfo=UTC).isoformat()}
    (folder / "session.json").write_text(json.dumps(session, indent=2), encoding="utf-8")
    return folder
