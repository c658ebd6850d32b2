"""The trained models a session uses, read once per process.

The parent checks every model and classifier a protocol needs before any participant runs
(`check_models`); what it loads stays in this process's cache, so participants run in the parent
(`--jobs 1`) read each file once. A spawned worker reads each file once, for all the participants
it runs; a Ray worker reads the copies its driver shipped (study.session.executors).
"""

from __future__ import annotations

from contextlib import closing
from pathlib import Path

from study.instrument.classifiers import Classifier
from study.session.design import needs_ego_classifier
from study.session.protocol.load import Protocol
from study.tasks import make_task
from study.tasks.base import Task
from study.trained import shipped
from study.trained.store import TaskModels, load_classifier, load_task_models

_MODELS: dict[tuple, TaskModels] = {}
_CLASSIFIERS: dict[tuple, Classifier] = {}


def _fingerprint(checkpoints: str | Path) -> tuple:
    """The folder's files by name, size and modification time: a model retrained or replaced in
    place (a notebook that trains, then runs again) is read afresh, without reading any file."""
    root = Path(checkpoints)
    if not root.is_dir():
        return ()
    return tuple(sorted((str(p.relative_to(root)), st.st_size, st.st_mtime_ns)
                        for p in root.rglob("*") if p.is_file() for st in (p.stat(),)))


def task_models(task: Task, methods: tuple[str, ...], checkpoints: str | Path, preset: str | None = None) -> TaskModels:
    """The methods and d_chi of `task` (an instance: its modalities) from `checkpoints`, loaded on
    first use in this process; a one-sentence UserError for a missing or stale model."""
    key = (task.name, tuple(methods), str(checkpoints), _fingerprint(checkpoints))
    if key not in _MODELS:
        _MODELS[key] = load_task_models(task.name, list(methods), task.modality_specs(), Path(checkpoints), preset=preset)
    return _MODELS[key]


def classifier(task: str, view: str, checkpoints: str | Path) -> Classifier:
    """The evaluation classifier of `task`/`view`, loaded on first use in this process."""
    key = (task, view, str(checkpoints), _fingerprint(checkpoints))
    if key not in _CLASSIFIERS:
        _CLASSIFIERS[key] = load_classifier(task, view, Path(checkpoints))
    return _CLASSIFIERS[key]


def check_models(protocol: Protocol, models: Path) -> dict:
    """Load every model and world classifier the protocol needs from `models` (never trains);
    returns the weights' checksums per task. A missing or stale model is a one-sentence UserError
    naming `leapt-study train --preset P --task T` (or `make models`)."""
    checksums = {}
    for task_name in protocol.tasks:
        with closing(make_task(task_name)) as task:
            checksums[task_name] = task_models(task, tuple(protocol.methods), models, preset=protocol.preset).checksums
        classifier(task_name, "world", models)
        if needs_ego_classifier(protocol):  # an information-gain policy reads a method's visual PT
            classifier(task_name, "ego", models)
    return checksums


def model_paths(protocol: Protocol, models: Path) -> list[str]:
    """Every model file a session of `protocol` reads from `models`, relative to it (shipped
    layout or a raw training folder, as study.trained.store reads them): what session.json
    checksums and what a Ray worker is sent."""
    names = [*protocol.methods, "perspective"]
    views = ("world", "ego") if needs_ego_classifier(protocol) else ("world",)
    if shipped.is_shipped(Path(models)):
        return [f"{t}/{n}{ext}" for t in protocol.tasks for n in [*names, *map(shipped.classifier_name, views)]
                for ext in (".json", ".safetensors")]
    return [*(f"{t}/{n}.pt" for t in protocol.tasks for n in names),
            *(f"classifiers/{t}_{v}.pt" for t in protocol.tasks for v in views)]


def model_file_checksums(protocol: Protocol, models: Path) -> dict[str, str]:
    """The sha256 of every file of `model_paths`, by relative path (after `check_models` has read
    them all, so each one exists)."""
    return {rel: shipped.file_sha256(Path(models) / rel) for rel in model_paths(protocol, models)}
