"""ELBO training loop and checkpoints.

A checkpoint carries everything needed to rebuild and trust the model: task, method, model config,
preset, modality specs, code version, the dataset checksum, a content checksum over the weights,
and (for resuming) the optimizer and random states. Long runs save every ``ckpt_every`` epochs
and resume from the last one.
"""

from __future__ import annotations

import hashlib
import math
import os
import pickle
import re
import reprlib
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from torch import nn

import leapt
from leapt.data import EpisodeBatches, check_specs, roles_read, to_batch
from leapt.dataset_io import Dataset, arrays_checksum
from leapt.methods import PERSPECTIVE, TRAINABLE
from leapt.models import ModelConfig, build_model
from leapt.nets import native_bf16
from leapt.perspective import PerspectiveModel
from leapt.presets import TrainPreset
from leapt.spec import ModalitySpec
from leapt.version import code_version

CHECKPOINT_FORMAT = 1
MODULES = TRAINABLE  #: what a checkpoint can hold: the registry's methods and d_chi


class CheckpointError(ValueError):
    """A checkpoint is missing, corrupt, or made for another task, method or code version."""


_REFUSED = re.compile(r"(unsupported GLOBAL \S+|Unsupported global: GLOBAL \S+|Unsupported operand \d+)")


def load_error(path: str | Path, err: Exception, fix: str) -> str:
    """One sentence for a file that ``torch.load(..., weights_only=True)`` could not read: a pickle
    the weights-only loader refuses (it names code to run, or objects beyond plain tensors) is
    called refused; anything else is truncated or corrupt. `fix` ends the sentence."""
    text = str(err)
    try:
        with open(path, "rb") as f:
            head = f.read(2)
    except OSError:
        head = b""
    found = _REFUSED.search(text) if isinstance(err, pickle.UnpicklingError) and "Weights only load failed" in text else None
    if found and ("GLOBAL" in found.group(1) or head[:1] == b"\x80"):  # names code to run, or a pickle of objects
        detail = found.group(1).replace("unsupported GLOBAL", "GLOBAL").replace("Unsupported global: ", "")
        return (f"{path}: refused: not a plain tensor checkpoint, it contains code or objects the safe loader "
                f"does not run ({detail}); do not load it elsewhere, delete it and {fix}")
    if head and head != b"PK" and head[:1] != b"\x80":
        return f"{path}: not a checkpoint file (neither a torch zip archive nor a pickle); delete it and {fix}"
    return f"{path}: truncated or corrupt checkpoint ({type(err).__name__}); delete it and {fix}"


def _check_fields(path: Path, ck: dict) -> None:
    """Each field a checkpoint is used by has the right type (a wrong one is a CheckpointError)."""
    sd = ck["state_dict"]
    if not isinstance(sd, dict) or not all(isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in sd.items()):
        raise CheckpointError(f"{path}: field `state_dict` is {_kind(sd)}, not a mapping of parameter names to tensors; "
                              "the file was not written by `leapt-study train`, delete it and retrain")
    for key, want in (("task", str), ("method", str), ("specs", list), ("config", dict), ("preset", dict),
                      ("history", list), ("finished", bool), ("epoch", int), ("step", int), ("val_episodes", list),
                      ("optimizer", dict), ("torch_rng", torch.Tensor), ("batch_rng", dict)):
        if key in ck and not isinstance(ck[key], want):
            raise CheckpointError(f"{path}: field `{key}` is {_kind(ck[key])}, not {want.__name__}; "
                                  "the file was not written by `leapt-study train`, delete it and retrain")
    for i, d in enumerate(ck.get("specs", [])):
        if not isinstance(d, dict):
            raise CheckpointError(f"{path}: field `specs[{i}]` is {_kind(d)}, not a modality dict; "
                                  "the file was not written by `leapt-study train`, delete it and retrain")


def _kind(value: object) -> str:
    """`an int (3)`-style description of a value for an error message."""
    shown = reprlib.repr(value)
    shown = shown if len(shown) <= 40 else shown[:37] + "..."
    name = type(value).__name__
    return f"{'an' if name[0] in 'aeiou' else 'a'} {name} ({shown})"


def content_checksum(state_dict: dict[str, torch.Tensor]) -> str:
    """sha256 over parameter names, dtypes, shapes and bytes, in name order (0-d tensors included):
    the one checksum of weights, for training checkpoints, shipped models and classifiers."""
    h = hashlib.sha256()
    for k in sorted(state_dict):
        t = state_dict[k].detach().cpu().contiguous()
        h.update(f"{k}|{t.dtype}|{tuple(t.shape)}".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def build_module(method: str, specs: list[ModalitySpec], cfg: ModelConfig) -> nn.Module:
    """A world model of ``method`` or, for ``perspective``, the d_chi model."""
    if method == PERSPECTIVE:
        return PerspectiveModel(specs, cfg)
    return build_model(method, specs, cfg)


def save_checkpoint(path: str | Path, module: nn.Module, meta: dict, optimizer: torch.optim.Optimizer | None = None, extra: dict | None = None) -> Path:
    """Write atomically (temp file + rename) so a crash never leaves a torn checkpoint."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sd = {k: v.detach().cpu().clone() for k, v in module.state_dict().items()}
    ck = dict(meta)
    ck.update(format=CHECKPOINT_FORMAT, leapt_version=leapt.__version__, code_version=code_version(), state_dict=sd, content_checksum=content_checksum(sd))
    if optimizer is not None:
        ck["optimizer"] = optimizer.state_dict()
    ck.update(extra or {})
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(ck, tmp)
    os.replace(tmp, path)
    return path


def read_checkpoint(path: str | Path, task: str | None = None, method: str | None = None) -> dict:
    """Load and verify a checkpoint dict; one-sentence :class:`CheckpointError` on any mismatch."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint; train it with `leapt-study train`")
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # truncation shows up as zip/pickle/EOF errors of several kinds
        raise CheckpointError(load_error(path, err, "retrain")) from None
    if not isinstance(ck, dict) or "state_dict" not in ck:
        what = "a dict without field `state_dict`" if isinstance(ck, dict) else _kind(ck)
        raise CheckpointError(f"{path}: not a leapt checkpoint (it holds {what}); delete it and retrain")
    if ck.get("format") != CHECKPOINT_FORMAT or ck.get("leapt_version") != leapt.__version__:
        raise CheckpointError(
            f"{path}: made by leapt {ck.get('leapt_version')!r} (format {ck.get('format')!r}), this code is "
            f"{leapt.__version__!r} (format {CHECKPOINT_FORMAT}); retrain it"
        )
    _check_fields(path, ck)
    if task is not None and ck.get("task") != task:
        raise CheckpointError(f"{path}: checkpoint is for task {ck.get('task')!r}, not {task!r}")
    if method is not None and ck.get("method") != method:
        raise CheckpointError(f"{path}: checkpoint is for method {ck.get('method')!r}, not {method!r}")
    if content_checksum(ck["state_dict"]) != ck.get("content_checksum"):
        raise CheckpointError(f"{path}: weights do not match the stored content checksum; the file was altered, retrain it")
    return ck


def load_checkpoint(
    path: str | Path, task: str | None = None, method: str | None = None, specs: list[ModalitySpec] | None = None
) -> tuple[nn.Module, dict]:
    """Rebuild the module stored at ``path``; returns (module in eval mode, checkpoint dict).
    With ``specs`` (the task's modalities now), a checkpoint trained on other modalities fails."""
    ck = read_checkpoint(path, task, method)
    if specs is not None:
        roles = roles_read(str(ck.get("method")))
        want = {s.name: s.to_dict() for s in specs if s.role in roles}
        have = {d["name"]: d for d in ck.get("specs", []) if d.get("role") in roles}
        if want != have:
            diff = sorted(k for k in set(want) | set(have) if want.get(k) != have.get(k))
            raise CheckpointError(f"{Path(path)}: trained on other modalities than the task declares now (differ: {diff}); retrain it")
    try:
        specs = [ModalitySpec.from_dict(d) for d in ck["specs"]]
        module = build_module(ck["method"], specs, ModelConfig.from_dict(ck["config"]))
        module.load_state_dict(ck["state_dict"])
    except (KeyError, ValueError, RuntimeError, TypeError, AttributeError) as err:
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise CheckpointError(f"{Path(path)}: cannot rebuild the model ({type(err).__name__}: {reason}); retrain it") from None
    return module.eval(), ck


def _metrics_str(m: dict[str, float]) -> dict[str, str]:
    return {k: f"{v:.3g}" for k, v in m.items()}


@torch.no_grad()
def evaluate(module: nn.Module, ds: Dataset, episodes: np.ndarray, batch_size: int, bf16: bool, seed: int = 0) -> dict[str, float]:
    """Mean metrics over held-out episodes (eval mode, seeded so repeated calls agree)."""
    if len(episodes) == 0:
        return {}
    module.eval()
    totals: dict[str, float] = {}
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        for i in range(0, len(episodes), batch_size):
            idx = episodes[i : i + batch_size]
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                _, m = module.loss(to_batch(ds, idx))
            for k, v in m.items():
                totals[k] = totals.get(k, 0.0) + v * len(idx)
    module.train()
    return {k: v / len(episodes) for k, v in totals.items()}


def train(
    method: str,
    ds: Dataset,
    train_idx: np.ndarray,
    val_idx: np.ndarray,
    cfg: ModelConfig,
    preset: TrainPreset,
    path: str | Path,
    seed: int = 0,
    resume: bool = True,
    progress: Callable | None = None,
    epochs: int | None = None,
) -> dict:
    """Train ``method`` (or ``perspective``) on whole-episode batches; checkpoints to ``path``.

    Resumes from ``path`` when it holds an unfinished run of the same task, method, config,
    preset, seed and dataset; returns the final checkpoint's metadata (history included).
    ``progress(total, desc)`` may return a bar with ``update(n)``, ``set_postfix(dict, refresh=)``
    and ``close()`` (e.g. ``tqdm``; leapt itself imports only torch and numpy)."""
    path = Path(path)
    preset = preset.for_method(method)
    task = ds.manifest.get("task", "unknown")
    check_specs(ds, ds.specs, f"dataset for {task}")
    data_sum = ds.manifest.get("checksum") or arrays_checksum(ds.arrays)
    epochs = preset.epochs if epochs is None else epochs
    # the preset's bf16 only where the CPU computes it natively (emulated it was 3.4x slower);
    # the run's settings record what was used, so a held-out re-check computes the same way
    settings = {**_run_settings(preset), "bf16": preset.bf16 and native_bf16()}
    meta = {
        "task": task, "method": method, "config": cfg.to_dict(), "preset": settings, "seed": seed,
        "specs": [s.to_dict() for s in ds.specs], "dataset_checksum": data_sum, "epochs": epochs,
        "train_episodes": [int(i) for i in train_idx], "val_episodes": [int(i) for i in val_idx],
    }
    torch.manual_seed(seed)
    module = build_module(method, ds.specs, cfg).train()
    opt = torch.optim.Adam(module.parameters(), lr=preset.lr)
    batches = EpisodeBatches(ds, train_idx, preset.batch_size, seed)
    start, history, finished = _resume(path, meta, module, opt, batches) if resume and path.is_file() else (0, [], None)
    if finished is not None:
        return finished
    _fit(module, opt, batches, ds, val_idx, preset, settings["bf16"], meta, path, start, history, progress)
    ck = read_checkpoint(path)
    return {k: v for k, v in ck.items() if k not in ("state_dict", "optimizer")}


def _resume(path: Path, meta: dict, module: nn.Module, opt: torch.optim.Optimizer,
            batches: EpisodeBatches) -> tuple[int, list, dict | None]:
    """Continue the run in ``path`` when it was made with the same settings: (first epoch,
    history, the finished run's metadata or None). A run with other settings starts afresh."""
    old = read_checkpoint(path)
    if not all(old.get(k) == v for k, v in meta.items()):
        changed = sorted(k for k, v in meta.items() if old.get(k) != v)
        print(f"{path}: made with other settings ({', '.join(changed)}); training from scratch", file=sys.stderr)
        return 0, [], None
    module.load_state_dict(old["state_dict"])
    opt.load_state_dict(old["optimizer"])
    torch.set_rng_state(old["torch_rng"])
    batches.rng.bit_generator.state = old["batch_rng"]
    done = {**{k: v for k, v in old.items() if k not in ("state_dict", "optimizer")}, "skipped": True}
    return old["epoch"], list(old["history"]), done if old.get("finished") else None


def _fit(module: nn.Module, opt: torch.optim.Optimizer, batches: EpisodeBatches, ds: Dataset, val_idx: np.ndarray,
         preset: TrainPreset, bf16: bool, meta: dict, path: Path, start: int, history: list,
         progress: Callable | None) -> None:
    """The epochs from ``start`` on: optimise, validate and checkpoint every ``ckpt_every``."""
    task, method, epochs = meta["task"], meta["method"], meta["epochs"]
    steps = len(batches) * (epochs - start)
    wall0 = time.perf_counter() - (history[-1].get("wall_s", 0.0) if history else 0.0)
    bar = progress(steps, f"{task}/{method}") if progress else _NoBar()
    step = start * len(batches)
    total = len(batches) * epochs
    for epoch in range(start, epochs):
        for batch in batches.epoch():
            for group in opt.param_groups:  # from the step alone, so a resumed run continues the curve
                group["lr"] = learning_rate(preset, step, total)
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                loss, m = module.loss(batch)
            if not math.isfinite(float(loss.detach())):
                raise FloatingPointError(f"{task}/{method}: loss became {float(loss.detach())} at step {step}; lower the learning rate")
            opt.zero_grad(set_to_none=True)
            loss.backward()
            nn.utils.clip_grad_norm_(module.parameters(), preset.grad_clip)
            opt.step()
            step += 1
            bar.update(1)
            bar.set_postfix(_metrics_str(m), refresh=False)
        last = epoch + 1 == epochs
        if (epoch + 1) % preset.ckpt_every == 0 or last:
            val = evaluate(module, ds, val_idx, preset.batch_size, bf16)
            history.append({"epoch": epoch + 1, "step": step, "wall_s": time.perf_counter() - wall0, "train": m, "val": val})
            extra = {"epoch": epoch + 1, "step": step, "finished": last, "history": history,
                     "torch_rng": torch.get_rng_state(), "batch_rng": batches.rng.bit_generator.state}
            save_checkpoint(path, module, meta, opt, extra)
    bar.close()


def learning_rate(preset: TrainPreset, step: int, total: int) -> float:
    """The rate of optimiser step ``step`` (0-based) of ``total``: the preset's ``lr`` throughout,
    or falling from it to 0 along a half cosine."""
    if preset.lr_schedule == "constant":
        return preset.lr
    if preset.lr_schedule == "cosine":
        return preset.lr * 0.5 * (1.0 + math.cos(math.pi * min(step, total) / max(total, 1)))
    raise ValueError(f"preset {preset.name!r}: lr_schedule {preset.lr_schedule!r} is not one of constant, cosine")


def _run_settings(preset: TrainPreset) -> dict:
    """The preset fields that shape a run (epoch counts are stored per run, so changing d_chi's
    epochs does not invalidate the world models' checkpoints)."""
    # method_batch is in batch_size by now (TrainPreset.for_method)
    skip = ("epochs", "pt_epochs", "episodes", "T", "method_batch")
    settings = {k: v for k, v in preset.to_dict().items() if k not in skip}
    if settings["lr_schedule"] == "constant":  # runs made before the field existed had a constant rate
        del settings["lr_schedule"]
    return settings


class _NoBar:
    """The progress bar used when the caller gives none: it shows nothing."""

    def update(self, n: int) -> None:
        """Ignore progress."""

    def set_postfix(self, *args, **kwargs) -> None:
        """Ignore the losses shown beside the bar."""

    def close(self) -> None:
        """Nothing to close."""
