"""Trajectory datasets on disk: one compressed `.npz` of arrays plus a `manifest.json`.

Arrays are shaped ``[episodes, T, *spec.shape]`` (labels ``[episodes, T]``). Loading needs only
numpy: the simulator is not imported.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from leapt.spec import ModalitySpec

FORMAT_VERSION = 1
ARRAYS_FILE = "data.npz"
MANIFEST_FILE = "manifest.json"


class DatasetError(ValueError):
    """A dataset on disk is missing, corrupt or does not match what was asked for."""


@dataclass
class Dataset:
    """Arrays keyed by modality name, the specs describing them, and the manifest."""

    specs: list[ModalitySpec]
    arrays: dict[str, np.ndarray]
    manifest: dict = field(default_factory=dict)

    @property
    def episodes(self) -> int:
        return next(iter(self.arrays.values())).shape[0]

    @property
    def T(self) -> int:
        return next(iter(self.arrays.values())).shape[1]

    def spec(self, name: str) -> ModalitySpec:
        for s in self.specs:
            if s.name == name:
                return s
        raise KeyError(name)

    def subset(self, episodes: np.ndarray | list[int]) -> Dataset:
        """The same dataset restricted to some episodes (for train/validation splits)."""
        idx = np.asarray(episodes)
        return Dataset(self.specs, {k: v[idx] for k, v in self.arrays.items()}, dict(self.manifest))


def arrays_checksum(arrays: dict[str, np.ndarray]) -> str:
    """sha256 over names, dtypes, shapes and bytes of all arrays, in name order."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def validate(specs: list[ModalitySpec], arrays: dict[str, np.ndarray], where: str = "dataset") -> None:
    """Every spec has an array of the declared per-step shape, with a shared [E, T]."""
    names = {s.name for s in specs}
    if set(arrays) != names:
        missing, extra = sorted(names - set(arrays)), sorted(set(arrays) - names)
        raise DatasetError(f"{where}: arrays and modality specs differ (missing {missing}, extra {extra})")
    lead = None
    for s in specs:
        a = arrays[s.name]
        if a.ndim < 2 or tuple(a.shape[2:]) != tuple(s.shape):
            raise DatasetError(f"{where}: modality {s.name!r} has shape {a.shape}, expected [E, T, *{s.shape}]")
        if lead is None:
            lead = a.shape[:2]
        elif a.shape[:2] != lead:
            raise DatasetError(f"{where}: modality {s.name!r} has [E, T] = {a.shape[:2]}, others {lead}")


def save_dataset(ds: Dataset, out_dir: str | Path) -> Path:
    """Write `ds` to `out_dir` (compressed arrays + manifest with checksum). Returns the folder."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    validate(ds.specs, ds.arrays, str(out))
    manifest = dict(ds.manifest)
    manifest.update(
        format_version=FORMAT_VERSION,
        episodes=ds.episodes,
        T=ds.T,
        modalities=[s.to_dict() for s in ds.specs],
        checksum=arrays_checksum(ds.arrays),
    )
    tmp = out / (ARRAYS_FILE + ".tmp")
    with open(tmp, "wb") as f:
        np.savez_compressed(f, **ds.arrays)
    tmp.replace(out / ARRAYS_FILE)
    (out / MANIFEST_FILE).write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    ds.manifest = manifest
    return out


def _manifest_specs(mpath: Path, manifest: dict) -> list[ModalitySpec]:
    """The manifest's `modalities`; a one-sentence DatasetError naming the field when it is
    missing or malformed."""
    fix = "re-run `leapt-study collect`"
    mods = manifest.get("modalities")
    if not isinstance(mods, list) or not mods:
        got = "missing" if "modalities" not in manifest else f"{type(mods).__name__} {str(mods)[:40]!r}"
        raise DatasetError(f"{mpath}: field `modalities` is {got}, not a non-empty list of modality specs; {fix}")
    specs = []
    for i, d in enumerate(mods):
        try:
            if not isinstance(d, dict):
                raise TypeError(f"a {type(d).__name__}, not an object")
            if not isinstance(d.get("name"), str) or not isinstance(d.get("shape"), list) or \
                    not all(isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in d["shape"]):
                raise TypeError("needs a string `name` and a `shape` list of sizes")
            specs.append(ModalitySpec.from_dict(d))
        except (KeyError, TypeError, ValueError) as err:
            reason = f"lacks {err}" if isinstance(err, KeyError) else str(err)
            raise DatasetError(f"{mpath}: field `modalities[{i}]` is not a modality spec ({reason}); {fix}") from None
    return specs


def load_dataset(path: str | Path, *, verify: bool = True) -> Dataset:
    """Read a dataset folder written by :func:`save_dataset`; checks format and checksum."""
    folder = Path(path)
    mpath, apath = folder / MANIFEST_FILE, folder / ARRAYS_FILE
    if not mpath.is_file() or not apath.is_file():
        raise DatasetError(f"{folder}: not a dataset folder (needs {MANIFEST_FILE} and {ARRAYS_FILE}); run `leapt-study collect` first")
    try:
        manifest = json.loads(mpath.read_text(encoding="utf-8"))
    except UnicodeDecodeError as err:
        raise DatasetError(f"{mpath}: manifest is not UTF-8 text (byte {err.start}: {err.reason}); "
                           "re-run `leapt-study collect`") from None
    except json.JSONDecodeError as err:
        raise DatasetError(f"{mpath}: manifest is not valid JSON ({err}); re-run `leapt-study collect`") from None
    except OSError as err:
        raise DatasetError(f"{mpath}: cannot read the manifest ({err.strerror or err}); check its permissions") from None
    if not isinstance(manifest, dict):
        raise DatasetError(f"{mpath}: manifest is a JSON {type(manifest).__name__}, not an object with fields "
                           "`format_version`, `modalities` and `checksum`; re-run `leapt-study collect`")
    if manifest.get("format_version") != FORMAT_VERSION:
        raise DatasetError(f"{mpath}: format_version {manifest.get('format_version')!r}, this code reads {FORMAT_VERSION}; re-collect the dataset")
    specs = _manifest_specs(mpath, manifest)
    try:
        with np.load(apath, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as err:  # zipfile/pickle errors differ by corruption kind
        raise DatasetError(f"{apath}: cannot read arrays ({type(err).__name__}: {err}); the file is corrupt, re-collect it") from None
    validate(specs, arrays, str(folder))
    if verify and arrays_checksum(arrays) != manifest.get("checksum"):
        raise DatasetError(f"{apath}: checksum does not match {MANIFEST_FILE}; the data were changed or truncated, re-collect them")
    return Dataset(specs, arrays, manifest)
