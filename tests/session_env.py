"""A tiny but real study environment for session tests: small datasets, briefly trained models
and both classifiers of each study task, all in a temporary folder (the real pipeline, just fewer
steps: tests/tiny_models.py). `tests/conftest.py` builds it once per test session."""

from __future__ import annotations

from pathlib import Path

from tiny_models import build_checkpoints

TASKS = ("fetch_tool", "table_assembly")


def build_env(root: Path) -> Path:
    """Collect, train and store everything a session of the smoke protocol (or an information-gain
    design of the same tasks) needs under `root`; returns the checkpoints dir, `root/checkpoints`
    (the datasets are in `root/data/<task>`)."""
    for task in TASKS:
        ckpt = build_checkpoints(root, task)
    return ckpt
