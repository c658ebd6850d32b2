"""Trained models for a session: load them, or train the missing ones first (the protocol's preset)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from leapt.train import CheckpointError, load_checkpoint, read_checkpoint
from study.errors import UserError

CHECKPOINTS = Path("checkpoints")


@dataclass
class TaskModels:
    """The world models of one task (by method), its d_chi and their checkpoint checksums."""

    models: dict
    perspective: object
    checksums: dict[str, str]


def checkpoint_path(task: str, method: str, root: Path = CHECKPOINTS) -> Path:
    return root / task / f"{method}.pt"


def _finished(path: Path, task: str, method: str, preset: str) -> bool:
    try:
        ck = read_checkpoint(path, task, method)
    except CheckpointError:
        return False
    return bool(ck.get("finished")) and ck.get("preset", {}).get("name") == preset


def ensure_trained(task: str, methods: list[str], preset: str, root: Path = CHECKPOINTS) -> None:
    """Train (or finish training) every model of `task` that has no finished `preset` checkpoint;
    the dataset (`data/` beside `root`) is collected first if missing."""
    from study.training import train_task_models

    missing = [m for m in [*methods, "perspective"] if not _finished(checkpoint_path(task, m, root), task, m, preset)]
    if missing:
        print(f"{task}: no finished '{preset}' checkpoint for {', '.join(missing)}; training now")
        train_task_models(task, missing, preset, root.parent / "data" / task, root / task)


def load_task_models(task: str, methods: list[str], specs, root: Path = CHECKPOINTS) -> TaskModels:
    """Load the finished checkpoints of `task` (eval mode); a clear error for a bad file."""
    models, sums = {}, {}
    try:
        for method in [*methods, "perspective"]:
            path = checkpoint_path(task, method, root)
            module, ck = load_checkpoint(path, task, method, specs=specs)
            sums[method] = ck["content_checksum"]
            models[method] = module.eval()
    except CheckpointError as err:
        raise UserError(str(err)) from None
    perspective = models.pop("perspective")
    return TaskModels(models, perspective, sums)
