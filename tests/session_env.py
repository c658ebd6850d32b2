"""A tiny but real study environment for session tests: small datasets, briefly trained models
and classifiers, all in a temporary folder (the real pipeline, just fewer steps)."""

from __future__ import annotations

from pathlib import Path

from study.collect import collect_dataset
from study.instrument.classifiers import TrainConfig, checkpoint_path, train_classifier
from study.session.protocol.load import METHODS
from study.trained.training import train_task_models

TASKS = ("fetch_tool", "table_assembly")


def build_env(root: Path) -> Path:
    """Collect, train and store everything a session needs under `root`; returns the checkpoints dir."""
    ckpt = root / "checkpoints"
    for task in TASKS:
        collect_dataset(task, episodes=6, seed=3, out_dir=root / "data" / task, progress=False)
        train_task_models(task, [*METHODS, "perspective"], "pilot", root / "data" / task, ckpt / task,
                          seed=0, epochs=1, resume=False, collect_if_missing=False)
        clf = train_classifier(task, "world", seed=0, config=TrainConfig(n_train_per_class=12, n_test_per_class=4, epochs=2))
        clf.save(checkpoint_path(task, "world", ckpt / "classifiers"))
    return ckpt
