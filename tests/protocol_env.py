"""Protocol texts of the protocol tests: the smoke protocol, a participant group to append to it,
the edits that change one value of it, and the toy tests' two-participant protocol."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SMOKE = (ROOT / "protocols" / "smoke.toml").read_text()

#: 250 generated scripted participants, to append to the smoke protocol
GROUP = """
[[participant_groups]]
count = 250
id_prefix = "Q"
seed_base = 10000
params = { coarse_rate = 0.1 }
distributions = { error_rate = { uniform = [0.0, 0.2] }, rt_median = { normal = [1.5, 0.5] }, rt_sigma = { choice = [0.2, 0.4] } }
"""


def sub(old: str, new: str) -> Callable[[str], str]:
    """An edit replacing the first `old` by `new`; it fails where the text holds no `old` (an edit
    that silently changed nothing would test the unedited protocol)."""
    def edit(s: str) -> str:
        assert old in s, old
        return s.replace(old, new, 1)
    return edit


def write(tmp_path: Path, text: str, name: str = "bad.toml") -> Path:
    """`text` as the protocol file `name` in `tmp_path`."""
    f = tmp_path / name
    f.write_text(text)
    return f


def toy(study_id: str, task: str, methods: list[str], episodes: int, particles: int) -> str:
    """A protocol of two scripted participants (T01, T02) on one task, as the toy tests run it."""
    return f"""
[study]
id = "{study_id}"
seed = 3
tasks = ["{task}"]
methods = {json.dumps(methods)}
episodes_per_task = {episodes}
particles = {particles}
model_preset = "pilot"

[[participants]]
id = "T01"
kind = "scripted"
seed = 1

[[participants]]
id = "T02"
kind = "scripted"
seed = 2
"""
