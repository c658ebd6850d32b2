"""Shipped models: trained weights that come with the project (`models/pilot/`).

Layout, per task::

    models/pilot/<task>/<name>.safetensors   weights only (bf16 world models, fp32 classifiers),
                                             no optimizer state, no pickle: nothing runs on load
    models/pilot/<task>/<name>.json          the sidecar: model config, preset, train seed,
                                             dataset checksum, code version, checksums and the
                                             held-out figures from training
    models/pilot/<task>/heldout/             a few held-out episodes of the training dataset
                                             (`leapt.dataset_io` format) to re-check the figures

Names: the four methods (``leapt_transformer``, ``leapt_gru``, ``baseline_s``, ``baseline_d``),
``perspective`` (d_chi) and the evaluation classifiers ``classifier_world``, ``classifier_ego``.

Trust: the sidecar records the sha256 of the weights file; the weights file's safetensors header
records the sha256 of the sidecar (without its ``weights`` block). Editing either file is refused.
Staleness: a model is stale, and refused with a sentence naming `make models`, when the code's
model config (`study.tasks.model_config`), the task's modalities, the parameter layout the code
builds (``architecture``) or ``leapt.__version__`` differ from what the sidecar records.

The exporter converts finished training checkpoints (`checkpoints/<task>/<method>.pt`,
`checkpoints/classifiers/<task>_<view>.pt`) into this layout: `leapt-study models export`.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from torch import nn

from study.errors import UserError

FORMAT = "leapt-shipped/1"
DEFAULT_FOLDER = Path("models/pilot")
SIZE_LIMIT_BYTES = 40 * 1024 * 1024  #: the whole shipped folder (issue 11)
WORLD_NAMES: tuple[str, ...] = ("leapt_transformer", "leapt_gru", "baseline_s", "baseline_d", "perspective")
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
    """Every model a task ships: the four methods, d_chi and the two classifiers."""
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


def tensors_checksum(tensors: dict[str, torch.Tensor]) -> str:
    """sha256 over names, dtypes, shapes and bytes, in name order (0-d tensors included)."""
    h = hashlib.sha256()
    for k in sorted(tensors):
        t = tensors[k].detach().cpu().contiguous()
        h.update(f"{k}|{t.dtype}|{tuple(t.shape)}".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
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
        "bytes": len(data), "sha256": hashlib.sha256(data).hexdigest(), "content_checksum": tensors_checksum(tensors),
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
    if tensors_checksum(tensors) != sidecar["weights"].get("content_checksum"):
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
    import leapt
    from leapt.data import roles_read
    from leapt.models import ModelConfig
    from leapt.models.base import config_diff
    from leapt.spec import ModalitySpec
    from leapt.train import build_module
    from study.tasks import model_config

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


def load_classifier(folder: Path, task: str, view: str):
    """A shipped evaluation classifier (`study.evaluation.classifiers.Classifier`), after every check."""
    from study.evaluation.classifiers import Classifier, SmallCNN
    from study.tasks import task_class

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


def load_heldout(folder: Path, task: str):
    """The held-out episodes shipped with `task` (a `leapt.dataset_io.Dataset`)."""
    from leapt.dataset_io import DatasetError, load_dataset

    path = Path(folder) / task / HELDOUT_DIR
    try:
        return load_dataset(path)
    except (DatasetError, OSError, KeyError) as err:
        raise ShippedModelError(f"{path}: {str(err).splitlines()[0]}; re-export with `leapt-study models export`, or run `make models`") from None


def world_figures(module: nn.Module, sample, sidecar: dict) -> dict[str, float]:
    """The held-out metrics of `module` on the shipped episodes, computed as training does."""
    from leapt.train import evaluate

    settings = sidecar.get("preset_settings", {})
    out = evaluate(module, sample, np.arange(sample.episodes), int(settings.get("batch_size", 16)),
                   bool(settings.get("bf16", True)))
    module.eval()
    return out


def figures_agree(got: dict[str, float], want: dict[str, float], rtol: float = RTOL) -> list[str]:
    """Names of the metrics in `want` that `got` misses or does not reproduce within `rtol`."""
    return [k for k, v in want.items() if k not in got or abs(got[k] - v) > rtol * max(1.0, abs(v))]


# ---- export ---------------------------------------------------------------------------------------
def _training_dataset(data: Path, task: str, checksum: str, source: Path):
    from leapt.dataset_io import DatasetError, load_dataset

    try:
        ds = load_dataset(data)
    except DatasetError as err:
        raise ShippedModelError(f"{err}; pass --data with the dataset {source} was trained on") from None
    if ds.manifest.get("checksum") != checksum:
        raise ShippedModelError(f"{data}: dataset checksum {str(ds.manifest.get('checksum'))[:12]} is not the "
                                f"{checksum[:12]} that {source} was trained on; pass --data with that dataset")
    return ds


def export_task(task: str, src: Path, out: Path, data: Path | None = None, dtype: str = "bfloat16",
                log: Callable[[str], None] | None = print) -> list[Path]:
    """Convert the finished training checkpoints of `task` under `src` into the shipped layout
    under `out`; returns the sidecars written. The dataset (default `<src>/../data/<task>`) gives
    the held-out episodes that are shipped beside the weights."""
    from leapt.data import TRAIN_ROLES
    from leapt.dataset_io import Dataset, save_dataset
    from leapt.models import ModelConfig
    from leapt.spec import ModalitySpec
    from leapt.train import CheckpointError, build_module, code_version, read_checkpoint
    from study.evaluation.classifiers import Classifier, SmallCNN
    from study.evaluation.classifiers import checkpoint_path as clf_path

    if dtype not in ("bfloat16", "float32"):
        raise ShippedModelError(f"--dtype {dtype!r} is not supported; use bfloat16 or float32")
    src, out = Path(src), Path(out)
    check_export_targets(out, task)
    data = Path(data) if data is not None else src.parent / "data" / task
    cks = {}
    for name in WORLD_NAMES:
        path = src / task / f"{name}.pt"
        if not path.is_file():
            raise ShippedModelError(f"{path}: missing; train it with `leapt-study train --preset pilot --task {task} --out {src / task}`")
        try:
            ck = read_checkpoint(path, task, name)
        except CheckpointError as err:
            raise ShippedModelError(f"{str(err).rstrip('.')} (with `leapt-study train --preset pilot --task {task}`)") from None
        if not ck.get("finished") or not ck.get("history"):
            raise ShippedModelError(f"{path}: training has not finished; run `leapt-study train --preset "
                                    f"{ck.get('preset', {}).get('name', 'pilot')} --task {task}` (it resumes)")
        cks[name] = (path, ck)
    vals = {tuple(ck["val_episodes"]) for _, ck in cks.values()}
    if len(vals) != 1:
        raise ShippedModelError(f"{src / task}: the models were trained on different held-out splits; retrain them with one "
                                f"`leapt-study train --preset pilot --task {task}`")
    sums = {ck["dataset_checksum"] for _, ck in cks.values()}
    if len(sums) != 1:
        raise ShippedModelError(f"{src / task}: the models were trained on different datasets; retrain them with one "
                                f"`leapt-study train --preset pilot --task {task}`")
    first_path, first = cks[WORLD_NAMES[0]]
    ds = _training_dataset(data, task, first["dataset_checksum"], first_path)
    picked = np.asarray(sorted(first["val_episodes"])[:SAMPLE_EPISODES], dtype=np.int64)
    keep = [s for s in ds.specs if s.role in TRAIN_ROLES]
    sample = Dataset(keep, {s.name: ds.arrays[s.name][picked] for s in keep},
                     {"task": task, "source_checksum": first["dataset_checksum"], "source_episodes": picked.tolist(),
                      "source_seed": ds.manifest.get("seed"), "source_size": ds.episodes,
                      "note": "held-out episodes of the training dataset, for re-checking the shipped models"})
    save_dataset(sample, out / task / HELDOUT_DIR)
    written = []
    for name, (path, ck) in cks.items():
        state = ck["state_dict"]
        stored = {k: (v.to(torch.bfloat16) if dtype == "bfloat16" and v.is_floating_point() else v) for k, v in state.items()}
        specs = [ModalitySpec.from_dict(d) for d in ck["specs"]]
        cfg = ModelConfig.from_dict(ck["config"])
        settings = dict(ck["preset"])
        fresh = {"preset_settings": settings}
        fp32 = build_module(name, specs, cfg)
        fp32.load_state_dict(state)
        shipped = build_module(name, specs, cfg)
        shipped.load_state_dict(_float32(stored))
        fig_fp32, fig_shipped = world_figures(fp32, sample, fresh), world_figures(shipped, sample, fresh)
        off = figures_agree(fig_shipped, fig_fp32, BF16_RTOL)
        if off:
            raise ShippedModelError(f"{path}: in {dtype} its held-out {off} move by more than {BF16_RTOL:.0%} from float32; "
                                    "export with --dtype float32")
        last = ck["history"][-1]
        sidecar = {
            "kind": "perspective" if name == "perspective" else "world_model", "method": name,
            "preset": settings.get("name"), "preset_settings": settings, "train_seed": ck["seed"], "epochs": ck["epochs"],
            "config": ck["config"], "specs": ck["specs"], "dataset_checksum": ck["dataset_checksum"],
            "code_version": ck["code_version"], "exported_with": code_version(), "leapt_version": ck["leapt_version"],
            "architecture": architecture(state),
            "source": {"file": str(path), "content_checksum": ck["content_checksum"], "steps": ck["step"]},
            "heldout": {"metrics": last["val"], "episodes": len(ck["val_episodes"]), "epoch": last["epoch"],
                        "train_wall_s": round(float(last.get("wall_s", 0.0)), 1),
                        "sample": {"episodes": picked.tolist(), "metrics": fig_shipped, "metrics_float32": fig_fp32,
                                   "rtol": RTOL}},
        }
        written.append(write_model(out, task, name, stored, sidecar))
        if log:
            shown = ", ".join(f"{k} {v:.3g}" for k, v in last["val"].items())
            log(f"{task}/{name}: {written[-1]} (held-out: {shown})")
    for view in CLASSIFIER_VIEWS:
        path = clf_path(task, view, src / "classifiers")
        name = classifier_name(view)
        if not path.is_file():
            raise ShippedModelError(f"{path}: missing; train it with `leapt-study classifiers train --task {task} --out {src / 'classifiers'}`")
        try:
            clf = Classifier.load(path)
        except (ValueError, RuntimeError, KeyError) as err:
            raise ShippedModelError(f"{str(err).splitlines()[0]}") from None
        state = {k: v.detach().cpu() for k, v in clf.model.state_dict().items()}
        if architecture(state) != architecture(SmallCNN(len(clf.classes)).state_dict()):
            raise ShippedModelError(f"{path}: made for another classifier network than the code's; retrain it with "
                                    f"`leapt-study classifiers train --task {task}`")
        sidecar = {
            "kind": "classifier", "view": view, "preset": "pilot", "classes": clf.classes, "train_seed": clf.seed,
            "n_train": clf.n_train, "code_version": code_version(), "exported_with": code_version(),
            "architecture": architecture(state), "source": {"file": str(path)},
            "heldout": {"accuracy": clf.accuracy, "renders": clf.n_test, "render_seed": clf.seed + 10_000},
        }
        written.append(write_model(out, task, name, state, sidecar))
        if log:
            log(f"{task}/{name}: {written[-1]} (held-out accuracy {clf.accuracy:.4f} on {clf.n_test} renders)")
    return written


def _json_object(path: Path) -> dict | None:
    try:
        value = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return value if isinstance(value, dict) else None


def _weights_format(path: Path) -> str | None:
    """The `format` in a safetensors file's header metadata (None when it is no such file)."""
    try:
        with open(path, "rb") as f:
            n = int.from_bytes(f.read(8), "little")
            header = json.loads(f.read(n)) if 0 < n <= 1 << 24 else None
    except (OSError, ValueError):
        return None
    meta = header.get("__metadata__") if isinstance(header, dict) else None
    return meta.get("format") if isinstance(meta, dict) else None


def check_export_targets(out: Path, task: str) -> None:
    """Refuse, before anything is written, an export --out that is a file, or files under
    `out/<task>/` that no export wrote: a sidecar of another format, weights without our header,
    or a held-out folder whose manifest is not the one an export writes."""
    from study.outputs import check_output_dir

    check_output_dir(out, "--out")
    folder = out / task
    check_output_dir(folder / HELDOUT_DIR, "--out")
    targets = []
    for name in all_names():
        side, weights = folder / f"{name}.json", folder / f"{name}.safetensors"
        targets += [(side, (_json_object(side) or {}).get("format") == FORMAT),
                    (weights, _weights_format(weights) == FORMAT)]
    manifest = folder / HELDOUT_DIR / "manifest.json"
    held_ours = "source_checksum" in (_json_object(manifest) or {})
    targets += [(manifest, held_ours), (folder / HELDOUT_DIR / "data.npz", held_ours)]
    for path, ours in targets:
        if path.is_dir() or (path.exists() and not ours):
            raise ShippedModelError(f"{path} exists and was not written by `leapt-study models export`; nothing was "
                                    "changed; move it away or pass another --out")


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
