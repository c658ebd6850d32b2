"""Shipped models: trained weights that come with the project (`models/pilot/`).

Layout, per task::

    models/pilot/<task>/<name>.safetensors   weights only (bf16 world models, fp32 classifiers),
                                             no optimizer state, no pickle: nothing runs on load
    models/pilot/<task>/<name>.json          the sidecar: model config, preset, train seed,
                                             dataset checksum, code version, checksums and the
                                             held-out figures from training
    models/pilot/<task>/heldout/             a few held-out episodes of the training dataset
                                             (`leapt.dataset_io` format) to re-check the figures

Names: the methods of the method registry (`leapt.methods.REGISTRY`: ``leapt_transformer``,
``leapt_gru``, ``baseline_s``, ``baseline_d``), ``perspective`` (d_chi) and the evaluation
classifiers ``classifier_world``, ``classifier_ego``.

Trust: the sidecar records the sha256 of the weights file; the weights file's safetensors header
records the sha256 of the sidecar (without its ``weights`` block). Editing either file is refused.
Staleness: a model is stale, and refused with a sentence naming `make models`, when the code's
model config (`study.tasks.model_config`), the task's modalities, the parameter layout the code
builds (``architecture``) or ``leapt.__version__`` differ from what the sidecar records.

The exporter (`study.trained.export`) converts finished training checkpoints into this layout:
`leapt-study models export`.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import torch
from torch import nn

import leapt
from leapt.config import config_diff
from leapt.data import roles_read
from leapt.dataset_io import Dataset, DatasetError, load_dataset
from leapt.methods import TRAINABLE
from leapt.models import ModelConfig
from leapt.spec import ModalitySpec
from leapt.train import build_module, content_checksum, evaluate
from study.errors import UserError
from study.instrument.classifiers import Classifier, SmallCNN
from study.tasks import model_config, task_class

FORMAT = "leapt-shipped/1"
DEFAULT_FOLDER = Path("models/pilot")
SIZE_LIMIT_BYTES = 40 * 1024 * 1024  #: the whole shipped folder (README, "Trained models": under 40 MB)
WORLD_NAMES = TRAINABLE  #: the registry's methods and d_chi (a live view: a method registered later is in it)
CLASSIFIER_VIEWS: tuple[str, ...] = ("world", "ego")
HELDOUT_DIR = "heldout"
SAMPLE_EPISODES = 4  #: held-out episodes shipped per task to re-check the figures
#: Re-computing a shipped model's held-out figures on the shipped episodes must agree with the
#: sidecar to |a - b| <= RTOL * max(1, |b|) (bf16 autocast on another CPU may round differently).
RTOL = 0.02
#: At export, the bf16 weights' figures on the shipped episodes may differ from the fp32 weights'
#: by at most this (relative to max(1, |fp32|)); else the export fails (use --dtype float32).
BF16_RTOL = 0.05
#: A classifier's accuracy on the first renders of its held-out stream may fall below the
#: sidecar's held-out accuracy by at most this (a few renders: one error is 1/12 .. 1/14).
ACCURACY_TOLERANCE = 0.10
CLASSIFIER_CHECK_PER_CLASS = 2


class ShippedModelError(UserError):
    """A shipped model is missing, altered, or stale for the code that loads it."""


def classifier_name(view: str) -> str:
    """File stem of the `view` classifier: ``classifier_<view>``."""
    return f"classifier_{view}"


def all_names() -> tuple[str, ...]:
    """Every model a task ships: the registry's methods, d_chi and the two classifiers."""
    return (*WORLD_NAMES, *(classifier_name(v) for v in CLASSIFIER_VIEWS))


def retrain_hint(task: str, name: str, preset: str = "pilot") -> str:
    """The commands that rebuild `name` of `task` (one clause, for the end of an error)."""
    if name.startswith("classifier_"):
        train = f"`leapt-study classifiers train --task {task}`"
    else:
        train = f"`leapt-study train --preset {preset} --task {task}`"
    return f"retrain with {train} and `leapt-study models export`, or run `make models`"


# ---- checksums ----------------------------------------------------------------------------------
def file_sha256(path: Path) -> str:
    """sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def architecture(state_dict: dict[str, torch.Tensor]) -> str:
    """sha256 of the parameter layout (names and shapes, not values or dtypes)."""
    text = "\n".join(f"{k}:{tuple(state_dict[k].shape)}" for k in sorted(state_dict))
    return hashlib.sha256(text.encode()).hexdigest()


def _canonical(sidecar: dict) -> bytes:
    """The sidecar without its `weights` block, as canonical JSON (what the weights header signs)."""
    body = {k: v for k, v in sidecar.items() if k != "weights"}
    return json.dumps(body, sort_keys=True, separators=(",", ":")).encode()


# ---- writing --------------------------------------------------------------------------------------
def _atomic_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_model(folder: Path, task: str, name: str, tensors: dict[str, torch.Tensor], sidecar: dict) -> Path:
    """Write `<folder>/<task>/<name>.safetensors` and its `.json` sidecar (weights first, then the
    sidecar, each atomically); returns the sidecar path."""
    from safetensors.torch import save

    out = Path(folder) / task
    out.mkdir(parents=True, exist_ok=True)
    tensors = {k: v.detach().cpu().contiguous() for k, v in tensors.items()}
    sidecar = {"format": FORMAT, "task": task, "name": name, **sidecar}
    meta = {"format": FORMAT, "sidecar_sha256": hashlib.sha256(_canonical(sidecar)).hexdigest()}
    data = save(tensors, metadata=meta)
    weights = out / f"{name}.safetensors"
    _atomic_bytes(weights, data)
    floats = {str(v.dtype).removeprefix("torch.") for v in tensors.values() if v.is_floating_point()}
    sidecar["weights"] = {
        "file": weights.name, "dtype": ",".join(sorted(floats)), "parameters": int(sum(v.numel() for v in tensors.values())),
        "bytes": len(data), "sha256": hashlib.sha256(data).hexdigest(), "content_checksum": content_checksum(tensors),
    }
    path = out / f"{name}.json"
    _atomic_bytes(path, (json.dumps(sidecar, indent=2, sort_keys=True) + "\n").encode())
    return path


# ---- reading --------------------------------------------------------------------------------------
def sidecar_path(folder: Path, task: str, name: str) -> Path:
    """Where the sidecar of `name` of `task` lives in a shipped folder."""
    return Path(folder) / task / f"{name}.json"


def read_model(folder: Path, task: str, name: str) -> tuple[dict, dict[str, torch.Tensor]]:
    """The verified sidecar and tensors of `name` of `task`; :class:`ShippedModelError` (one
    sentence) when a file is missing, unreadable or altered."""
    from safetensors import SafetensorError
    from safetensors.torch import load

    side, weights = sidecar_path(folder, task, name), Path(folder) / task / f"{name}.safetensors"
    for p in (weights, side):
        if not p.is_file():
            raise ShippedModelError(f"{p}: missing; {retrain_hint(task, name)}")
    try:
        sidecar = json.loads(side.read_text(encoding="utf-8"))
    except UnicodeDecodeError as err:
        raise ShippedModelError(f"{side}: not UTF-8 text (byte {err.start}: {err.reason}); restore it from git or "
                                f"{retrain_hint(task, name)}") from None
    except json.JSONDecodeError as err:
        raise ShippedModelError(f"{side}: not valid JSON ({err.__class__.__name__}); restore it from git or {retrain_hint(task, name)}") from None
    if not isinstance(sidecar, dict):
        raise ShippedModelError(f"{side}: a JSON {type(sidecar).__name__}, not a sidecar object (fields `format`, "
                                f"`weights`, ...); restore it from git or {retrain_hint(task, name)}")
    if sidecar.get("format") != FORMAT:
        raise ShippedModelError(f"{side}: field `format` is {sidecar.get('format')!r}, this code reads {FORMAT!r}; {retrain_hint(task, name)}")
    need(sidecar, side, "weights", dict, task, name)
    if sidecar.get("task") != task or sidecar.get("name") != name:
        raise ShippedModelError(f"{side}: fields `task`/`name` say {sidecar.get('task')!r}/{sidecar.get('name')!r}, "
                                f"not {task!r}/{name!r}; restore the file from git or {retrain_hint(task, name)}")
    data = weights.read_bytes()
    want = sidecar["weights"].get("sha256")
    if hashlib.sha256(data).hexdigest() != want:
        raise ShippedModelError(f"{weights}: its sha256 does not match field `weights.sha256` of {side.name} "
                                f"(the file was altered or truncated); restore it from git or {retrain_hint(task, name)}")
    try:
        tensors = load(data)
        n = int.from_bytes(data[:8], "little")
        meta = json.loads(data[8:8 + n]).get("__metadata__") or {}  # the safetensors header
    except (SafetensorError, OSError, ValueError) as err:
        raise ShippedModelError(f"{weights}: not a readable safetensors file ({str(err).splitlines()[0]}); {retrain_hint(task, name)}") from None
    if meta.get("sidecar_sha256") != hashlib.sha256(_canonical(sidecar)).hexdigest():
        raise ShippedModelError(f"{side}: its content does not match the checksum stored in {weights.name} "
                                f"(the sidecar was edited); restore it from git or {retrain_hint(task, name)}")
    if content_checksum(tensors) != sidecar["weights"].get("content_checksum"):
        raise ShippedModelError(f"{weights}: tensors do not match field `weights.content_checksum` of {side.name}; {retrain_hint(task, name)}")
    return sidecar, tensors


def need(sidecar: dict, side: Path, field: str, kind: type | tuple[type, ...], task: str, name: str):
    """The value at the dotted `field` of a sidecar, or a :class:`ShippedModelError` naming the
    field when it is missing or not of `kind`."""
    value: object = sidecar
    for key in field.split("."):
        value = value.get(key) if isinstance(value, dict) else None
    if not isinstance(value, kind) or (isinstance(value, bool) and kind is not bool):
        got = "missing" if value is None else f"a {type(value).__name__}"
        want = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
        raise ShippedModelError(f"{side}: field `{field}` is {got}, not {want}; restore the file from git or "
                                f"{retrain_hint(task, name)}")
    return value


def _float32(tensors: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    return {k: v.float() if v.is_floating_point() else v for k, v in tensors.items()}


def _stale(side: Path, what: str, task: str, name: str, preset: str) -> ShippedModelError:
    return ShippedModelError(f"{side}: stale, {what}; {retrain_hint(task, name, preset)}")


def check_world_current(sidecar: dict, side: Path, task: str, name: str, specs: list | None) -> nn.Module:
    """Raise when the code now builds another model than the sidecar describes; else return the
    freshly built (untrained) module of the code's config, ready for the weights."""

    preset = str(sidecar.get("preset", "pilot"))
    if sidecar.get("leapt_version") != leapt.__version__:
        raise _stale(side, f"made by leapt {sidecar.get('leapt_version')!r}, this code is {leapt.__version__!r}", task, name, preset)
    want = model_config(task).to_dict()
    diff = config_diff(name, need(sidecar, side, "config", dict, task, name), want)
    if diff:
        raise _stale(side, f"field `config` differs from the code's model_config({task!r}) in {diff}", task, name, preset)
    try:
        stored_specs = [ModalitySpec.from_dict(d) for d in need(sidecar, side, "specs", list, task, name)]
    except (KeyError, TypeError, ValueError, AttributeError) as err:
        raise ShippedModelError(f"{side}: field `specs` holds an entry that is not a modality spec "
                                f"({type(err).__name__}: {err}); {retrain_hint(task, name, preset)}") from None
    if specs is not None:
        roles = roles_read(name)
        now = {s.name: s.to_dict() for s in specs if s.role in roles}
        then = {s.name: s.to_dict() for s in stored_specs if s.role in roles}
        if now != then:
            diff = sorted(k for k in set(now) | set(then) if now.get(k) != then.get(k))
            raise _stale(side, f"trained on other modalities than the task declares now (differ: {diff})", task, name, preset)
    module = build_module(name, list(specs) if specs is not None else stored_specs, ModelConfig.from_dict(want))
    if architecture(module.state_dict()) != sidecar.get("architecture"):
        raise _stale(side, f"the code builds another {name} network than field `architecture` records", task, name, preset)
    return module


def load_world(folder: Path, task: str, name: str, specs: list | None = None,
               preset: str | None = None) -> tuple[nn.Module, dict]:
    """A shipped world model or d_chi (eval mode, fp32) and its sidecar, after every check."""
    sidecar, tensors = read_model(folder, task, name)
    side = sidecar_path(folder, task, name)
    if sidecar.get("kind") not in ("world_model", "perspective"):
        raise ShippedModelError(f"{side}: field `kind` is {sidecar.get('kind')!r}, not a world model; {retrain_hint(task, name)}")
    if preset is not None and sidecar.get("preset") != preset:
        raise ShippedModelError(f"{side}: field `preset` is {sidecar.get('preset')!r} but the protocol asks for {preset!r}; "
                                f"train them with `leapt-study train --preset {preset} --task {task}` and pass --models checkpoints")
    need(sidecar, side, "heldout.sample.metrics", dict, task, name)  # what `models verify` re-computes
    need(sidecar, side, "preset_settings", dict, task, name)
    module = check_world_current(sidecar, side, task, name, specs)
    try:
        module.load_state_dict(_float32(tensors))
    except RuntimeError as err:
        raise _stale(side, f"the weights do not fit the code's network ({str(err).splitlines()[0]})", task, name,
                     str(sidecar.get("preset", "pilot"))) from None
    return module.eval(), sidecar


def load_classifier(folder: Path, task: str, view: str) -> Classifier:
    """A shipped evaluation classifier (`study.instrument.classifiers.Classifier`), after every check."""

    name = classifier_name(view)
    sidecar, tensors = read_model(folder, task, name)
    side = sidecar_path(folder, task, name)
    classes = list(task_class(task).label_classes)
    if sidecar.get("kind") != "classifier" or sidecar.get("view") != view:
        raise ShippedModelError(f"{side}: fields `kind`/`view` are {sidecar.get('kind')!r}/{sidecar.get('view')!r}, "
                                f"expected 'classifier'/{view!r}; {retrain_hint(task, name)}")
    if sidecar.get("classes") != classes:
        raise _stale(side, f"field `classes` {sidecar.get('classes')} differs from the task's {classes}", task, name, "pilot")
    model = SmallCNN(len(classes))
    if architecture(model.state_dict()) != sidecar.get("architecture"):
        raise _stale(side, "the code builds another classifier network than field `architecture` records", task, name, "pilot")
    try:
        model.load_state_dict(tensors)
    except RuntimeError as err:
        raise _stale(side, f"the weights do not fit the code's classifier network ({str(err).splitlines()[0]})",
                     task, name, "pilot") from None
    model.eval()
    accuracy = need(sidecar, side, "heldout.accuracy", (int, float), task, name)
    renders = need(sidecar, side, "heldout.renders", int, task, name)
    need(sidecar, side, "heldout.render_seed", int, task, name)  # what `models verify` renders with
    n_train = need(sidecar, side, "n_train", int, task, name)
    seed = need(sidecar, side, "train_seed", int, task, name)
    return Classifier(task, view, classes, model, float(accuracy), n_train, renders, seed)


def load_heldout(folder: Path, task: str) -> Dataset:
    """The held-out episodes shipped with `task` (a `leapt.dataset_io.Dataset`)."""

    path = Path(folder) / task / HELDOUT_DIR
    try:
        return load_dataset(path)
    except (DatasetError, OSError, KeyError) as err:
        raise ShippedModelError(f"{path}: {str(err).splitlines()[0]}; re-export with `leapt-study models export`, or run `make models`") from None


def world_figures(module: nn.Module, sample: Dataset, sidecar: dict) -> dict[str, float]:
    """The held-out metrics of `module` on the shipped episodes, computed as training does."""

    settings = sidecar.get("preset_settings", {})
    out = evaluate(module, sample, np.arange(sample.episodes), int(settings.get("batch_size", 16)),
                   bool(settings.get("bf16", True)))
    module.eval()
    return out


def figures_agree(got: dict[str, float], want: dict[str, float], rtol: float = RTOL) -> list[str]:
    """Names of the metrics in `want` that `got` misses or does not reproduce within `rtol`."""
    return [k for k, v in want.items() if k not in got or abs(got[k] - v) > rtol * max(1.0, abs(v))]


def folder_bytes(folder: Path) -> int:
    """Total size of the files under `folder`."""
    return sum(p.stat().st_size for p in Path(folder).rglob("*") if p.is_file())


def shipped_tasks(folder: Path) -> list[str]:
    """Tasks with at least one shipped weights file under `folder`."""
    folder = Path(folder)
    return sorted(p.name for p in folder.iterdir() if p.is_dir() and any(p.glob("*.safetensors"))) if folder.is_dir() else []


def is_shipped(folder: Path) -> bool:
    """Whether `folder` is in the shipped layout (as opposed to a raw `checkpoints/` training
    folder, which holds `.pt` files and the trainer's `checks.json`)."""
    return bool(shipped_tasks(folder))
