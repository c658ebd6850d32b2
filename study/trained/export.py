"""The model export: finished training checkpoints into the shipped layout of `study.trained.shipped`.

The exporter converts finished training checkpoints (`checkpoints/<task>/<method>.pt`,
`checkpoints/classifiers/<task>_<view>.pt`) into that layout: `leapt-study models export`.
:func:`check_export_targets` refuses, before anything is written, an --out holding files that
no export wrote.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from leapt.data import TRAIN_ROLES
from leapt.dataset_io import Dataset, DatasetError, load_dataset, save_dataset
from leapt.models import ModelConfig
from leapt.spec import ModalitySpec
from leapt.train import CheckpointError, build_module, code_version, read_checkpoint
from study.instrument.classifiers import SmallCNN, load_stored_classifier
from study.instrument.classifiers import checkpoint_path as clf_path
from study.outputs import check_output_dir
from study.trained.shipped import (
    BF16_RTOL,
    CLASSIFIER_VIEWS,
    FORMAT,
    HELDOUT_DIR,
    RTOL,
    SAMPLE_EPISODES,
    WORLD_NAMES,
    ShippedModelError,
    _float32,
    all_names,
    architecture,
    classifier_name,
    figures_agree,
    world_figures,
    write_model,
)


def _training_dataset(data: Path, task: str, checksum: str, source: Path):

    try:
        ds = load_dataset(data)
    except DatasetError as err:
        raise ShippedModelError(f"{err}; pass --data with the dataset {source} was trained on") from None
    if ds.manifest.get("checksum") != checksum:
        raise ShippedModelError(f"{data}: dataset checksum {str(ds.manifest.get('checksum'))[:12]} is not the "
                                f"{checksum[:12]} that {source} was trained on; pass --data with that dataset")
    return ds


def export_task(task: str, src: Path, out: Path, data: Path | None = None, dtype: str = "bfloat16",
                log: Callable[[str], None] | None = print, only: tuple[str, ...] | None = None) -> list[Path]:
    """Convert the finished training checkpoints of `task` under `src` into the shipped layout
    under `out`; returns the sidecars written. The dataset (default `<src>/../data/<task>`) gives
    the held-out episodes that are shipped beside the weights.

    `only` (names of `all_names()`) exports those alone and keeps the other shipped models of the
    task, which must have been trained on the same dataset and held-out split."""
    if dtype not in ("bfloat16", "float32"):
        raise ShippedModelError(f"--dtype {dtype!r} is not supported; use bfloat16 or float32")
    names = _export_names(only)
    src, out = Path(src), Path(out)
    check_export_targets(out, task)
    data = Path(data) if data is not None else src.parent / "data" / task
    cks = _world_checkpoints(task, src, [n for n in WORLD_NAMES if n in names])
    written = []
    if cks:
        first_path, first = next(iter(cks.values()))
        picked = np.asarray(sorted(first["val_episodes"])[:SAMPLE_EPISODES], dtype=np.int64)
        # the kept models' sidecars are checked before the dataset is read
        _check_kept(out, task, [n for n in WORLD_NAMES if n not in names], first["dataset_checksum"], picked)
        ds = _training_dataset(data, task, first["dataset_checksum"], first_path)
        sample = _heldout_sample(task, ds, first, picked, out)
        for name, (path, ck) in cks.items():
            written.append(_export_world(task, name, path, ck, sample, picked, out, dtype, log))
    for view in CLASSIFIER_VIEWS:
        if classifier_name(view) in names:
            written.append(_export_classifier(task, view, src, out, log))
    return written


def _export_names(only: tuple[str, ...] | None) -> set[str]:
    """The model names an export writes: all of them, or the valid subset `only`."""
    if only is None:
        return set(all_names())
    unknown = sorted(set(only) - set(all_names()))
    if unknown or not only:
        raise ShippedModelError(f"--only {','.join(only)}: {', '.join(unknown) or 'nothing'} is not a shipped model; "
                                f"name some of {', '.join(all_names())}")
    return set(only)


def _check_kept(out: Path, task: str, kept: list[str], checksum: str, picked: np.ndarray) -> None:
    """Refuse a partial export whose kept world models (or d_chi) were trained on another dataset
    or held-out split than the exported ones: the folder's held-out sample would not fit them."""
    for name in kept:
        side = out / task / f"{name}.json"
        sidecar = _json_object(side)
        if sidecar is None:
            raise ShippedModelError(f"{side}: missing, and --only does not export {name}; add it to --only")
        if sidecar.get("dataset_checksum") != checksum:
            raise ShippedModelError(f"{side}: field `dataset_checksum` is not the exported models' {checksum[:12]}; "
                                    f"retrain {name} on that dataset and add it to --only")
        episodes = ((sidecar.get("heldout") or {}).get("sample") or {}).get("episodes")
        if episodes != picked.tolist():
            raise ShippedModelError(f"{side}: field `heldout.sample.episodes` is not the exported models' held-out "
                                    f"split; retrain {name} with the same --seed and add it to --only")


def _world_checkpoints(task: str, src: Path, names: list[str]) -> dict[str, tuple[Path, dict]]:
    """The finished checkpoints `names` (world models and d_chi) of `task` under `src` (name ->
    (path, checkpoint)); refused unless all of them share one held-out split and one dataset."""

    cks = {}
    for name in names:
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
    if len(vals) > 1:
        raise ShippedModelError(f"{src / task}: the models were trained on different held-out splits; retrain them with one "
                                f"`leapt-study train --preset pilot --task {task}`")
    sums = {ck["dataset_checksum"] for _, ck in cks.values()}
    if len(sums) > 1:
        raise ShippedModelError(f"{src / task}: the models were trained on different datasets; retrain them with one "
                                f"`leapt-study train --preset pilot --task {task}`")
    return cks


def _heldout_sample(task: str, ds: Dataset, first: dict, picked: np.ndarray, out: Path) -> Dataset:
    """Save the held-out episodes `picked` of the training dataset `ds` beside the weights;
    returns that sample."""

    keep = [s for s in ds.specs if s.role in TRAIN_ROLES]
    sample = Dataset(keep, {s.name: ds.arrays[s.name][picked] for s in keep},
                     {"task": task, "source_checksum": first["dataset_checksum"], "source_episodes": picked.tolist(),
                      "source_seed": ds.manifest.get("seed"), "source_size": ds.episodes,
                      "note": "held-out episodes of the training dataset, for re-checking the shipped models"})
    save_dataset(sample, out / task / HELDOUT_DIR)
    return sample


def _export_world(task: str, name: str, path: Path, ck: dict, sample: Dataset, picked: np.ndarray, out: Path, dtype: str,
                  log: Callable[[str], None] | None) -> Path:
    """Write world model or d_chi `name` in `dtype`, once its held-out figures on `sample` agree
    with the float32 weights'; returns its sidecar."""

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
    written = write_model(out, task, name, stored, sidecar)
    if log:
        shown = ", ".join(f"{k} {v:.3g}" for k, v in last["val"].items())
        log(f"{task}/{name}: {written} (held-out: {shown})")
    return written


def _export_classifier(task: str, view: str, src: Path, out: Path, log: Callable[[str], None] | None) -> Path:
    """Write the `view` evaluation classifier of `task` (from `<src>/classifiers`); returns its sidecar."""

    path = clf_path(task, view, src / "classifiers")
    name = classifier_name(view)
    try:
        clf = load_stored_classifier(task, view, src / "classifiers")  # missing, corrupt or stale: one sentence
    except ValueError as err:
        raise ShippedModelError(str(err)) from None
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
    written = write_model(out, task, name, state, sidecar)
    if log:
        log(f"{task}/{name}: {written} (held-out accuracy {clf.accuracy:.4f} on {clf.n_test} renders)")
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

