"""Tiny trained models of one task for the session, shipped-model and streaming tests: a 6-episode
dataset, the five models trained for one epoch, both classifiers trained briefly (the real
pipeline, at the code's model config, just far fewer steps). Nothing here is a usable model."""

from __future__ import annotations

from pathlib import Path

from study.collect import collect_dataset
from study.instrument.classifiers import TrainConfig, checkpoint_path, train_classifier
from study.session.protocol.load import METHODS
from study.trained.training import train_task_models

TASK = "fetch_tool"
CLASSIFIER_SIZES = TrainConfig(n_train_per_class=12, n_test_per_class=4, epochs=2)


def build_checkpoints(root: Path, task: str = TASK) -> Path:
    """Collect, train and store a raw training folder under `root`; returns `root/checkpoints`
    (the dataset is in `root/data/<task>`, where `leapt-study models export` looks for it)."""
    ckpt = root / "checkpoints"
    collect_dataset(task, episodes=6, seed=3, out_dir=root / "data" / task, progress=False)
    train_task_models(task, [*METHODS, "perspective"], "pilot", root / "data" / task, ckpt / task,
                      seed=0, epochs=1, resume=False, collect_if_missing=False)
    for view in ("world", "ego"):
        clf = train_classifier(task, view, seed=0, config=CLASSIFIER_SIZES)
        clf.save(checkpoint_path(task, view, ckpt / "classifiers"))
    return ckpt


def export_tiny(root: Path, task: str = TASK) -> dict[str, Path]:
    """The tiny checkpoints of `task` under `root` (built by :func:`build_checkpoints` unless
    `root/checkpoints` holds them already) and their export in the shipped format, `root/models`."""
    from study.cli import main

    ckpt = root / "checkpoints"
    if not (ckpt / task).is_dir():
        build_checkpoints(root, task)
    out = root / "models"
    assert main(["models", "export", "--from", str(ckpt), "--out", str(out), "--task", task]) == 0
    return {"root": root, "ckpt": ckpt, "models": out}
