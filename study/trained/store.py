"""The trained models a session, `evaluate` and the benches use: load them, never train them.

By default they come from the shipped folder `models/pilot/` (see `study.trained.shipped`). `--models
DIR` points at another set: another shipped-format folder, or a raw training folder such as
`checkpoints/` (`<task>/<method>.pt`, `classifiers/<task>_<view>.pt`). A missing, altered or
stale model is a :class:`study.errors.UserError` whose one sentence names the command that
rebuilds it (`leapt-study train --preset pilot --task T`, or `make models`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from torch import nn

from leapt.config import config_diff
from leapt.spec import ModalitySpec
from leapt.train import CheckpointError, load_checkpoint
from study.errors import UserError
from study.instrument.classifiers import Classifier, load_stored_classifier
from study.tasks import model_config
from study.trained import shipped

CHECKPOINTS = Path("checkpoints")  #: where `leapt-study train` writes (training checkpoints)
DEFAULT_MODELS = shipped.DEFAULT_FOLDER  #: what run / evaluate / bench use unless told otherwise


@dataclass
class TaskModels:
    """The world models of one task (by method), its d_chi and their weight checksums."""

    models: dict
    perspective: object
    checksums: dict[str, str]


def checkpoint_path(task: str, method: str, root: Path = CHECKPOINTS) -> Path:
    """A training checkpoint: `<root>/<task>/<method>.pt`."""
    return root / task / f"{method}.pt"


def check_folder(root: Path) -> None:
    """A clear error when `root` holds no models at all (e.g. a fresh clone before `make models`)."""
    root = Path(root)
    if root.is_file():
        raise UserError(f"--models {root} is a file; give the models folder (default {DEFAULT_MODELS})")
    if not root.is_dir() or not (shipped.is_shipped(root) or any(root.glob("*/*.pt"))):
        raise UserError(f"{root}: no trained models here; run `make models` "
                        f"(or `leapt-study train --preset pilot --task T` and pass --models checkpoints)")


def _raw_module(root: Path, task: str, name: str, specs: list[ModalitySpec] | None, preset: str | None) -> tuple[nn.Module, str]:
    """A model from a raw training folder, held to the same rules as a shipped one."""

    path = checkpoint_path(task, name, root)
    hint = f"train it with `leapt-study train --preset {preset or 'pilot'} --task {task}`"
    try:
        module, ck = load_checkpoint(path, task, name, specs=specs)
    except CheckpointError as err:
        raise UserError(f"{str(err).rstrip('.')} ({hint})") from None
    if not ck.get("finished"):
        raise UserError(f"{path}: training has not finished; {hint} (it resumes)")
    if preset is not None and ck.get("preset", {}).get("name") != preset:
        raise UserError(f"{path}: trained with preset {ck.get('preset', {}).get('name')!r}, the protocol asks for {preset!r}; {hint}")
    diff = config_diff(name, ck.get("config", {}), model_config(task).to_dict())
    if diff:
        raise UserError(f"{path}: stale, its model config differs from the code's model_config({task!r}) in {diff}; {hint}")
    return module.eval(), ck["content_checksum"]


def load_module(task: str, name: str, specs: list[ModalitySpec] | None = None, root: Path = DEFAULT_MODELS, preset: str | None = None) -> tuple[nn.Module, str]:
    """One world model or d_chi of `task` from `root` (either format): (module in eval mode, weights checksum)."""
    root = Path(root)
    if shipped.is_shipped(root):
        module, sidecar = shipped.load_world(root, task, name, specs, preset)
        return module, sidecar["weights"]["content_checksum"]
    return _raw_module(root, task, name, specs, preset)


def load_task_models(task: str, methods: list[str], specs: list[ModalitySpec] | None, root: Path = DEFAULT_MODELS,
                     preset: str | None = None) -> TaskModels:
    """Load the methods and d_chi of `task` (eval mode); a one-sentence UserError for any problem."""
    check_folder(root)
    models, sums = {}, {}
    for name in [*methods, "perspective"]:
        models[name], sums[name] = load_module(task, name, specs, root, preset)
    perspective = models.pop("perspective")
    return TaskModels(models, perspective, sums)


def load_classifier(task: str, view: str, root: Path = DEFAULT_MODELS) -> Classifier:
    """The evaluation classifier of `task`/`view` from `root` (either format); never trains one."""

    root = Path(root)
    check_folder(root)
    if shipped.is_shipped(root):
        return shipped.load_classifier(root, task, view)
    try:
        return load_stored_classifier(task, view, root / "classifiers")
    except ValueError as err:
        raise UserError(str(err)) from None
