"""Reading `.rrd` files back: verify, repair, and their entities, rows and properties.

Everything here goes through the `rerun` CLI (`rerun rrd verify`, `rerun rrd optimize`) or
`rerun.chunk.RrdReader` (rerun-sdk[catalog]); :class:`RecordingError` is what a torn or unreadable
file, or a missing CLI, raises.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from study.errors import UserError
from study.recording.layout import TIMELINE_STEP


class RecordingError(UserError):
    """A recording file is torn, unreadable, or the rerun CLI is missing."""


# ---- the rerun CLI and reading back --------------------------------------------------------------
def rerun_executable() -> str:
    """The `rerun` CLI shipped with rerun-sdk in this environment (falls back to PATH)."""
    beside = Path(sys.executable).parent / "rerun"
    found = str(beside) if beside.exists() else shutil.which("rerun")
    if found is None:
        raise RecordingError("the rerun CLI is not installed; run `pip install rerun-sdk[catalog]==0.41.*`")
    return found


def _run_cli(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "RERUN_ANALYTICS": "0"}  # no telemetry from tests and sessions
    return subprocess.run([rerun_executable(), *args], capture_output=True, text=True, env=env, check=False)


def _last_line(text: str) -> str:
    lines = [ln.strip() for ln in text.strip().splitlines() if ln.strip()]
    return lines[-1] if lines else "no output"


def verify_recording(path: str | Path, *, check_footers: bool = True) -> None:
    """Run `rerun rrd verify` on `path`; raise :class:`RecordingError` if it fails."""
    path = Path(path)
    if not path.exists():
        raise RecordingError(f"{path}: no such recording")
    out = _run_cli("rrd", "verify", f"--check-footers={str(check_footers).lower()}", str(path))
    if out.returncode != 0:
        raise RecordingError(f"{path}: rerun rrd verify failed: {_last_line(out.stderr + out.stdout)}")


def repair_recording(path: str | Path) -> Path:
    """Rewrite a torn recording (a killed writer leaves no footer) with `rerun rrd optimize`.

    The repaired file replaces `path` atomically only once it verifies; returns `path`.
    """
    return _optimized(path, "repair")


def compact_recording(path: str | Path) -> Path:
    """Merge a finished recording's chunks (`rerun rrd optimize`): the writer flushes every
    ~200 ms, so a live session leaves one row per chunk, and each chunk carries its own schema,
    more bytes than most rows. The same rows; replaces `path` atomically once it verifies."""
    return _optimized(path, "compact")


def _optimized(path: str | Path, purpose: str) -> Path:
    path = Path(path)
    if not path.exists():
        raise RecordingError(f"{path}: no such recording")
    tmp = path.with_name(f"{path.name}.{purpose}.rrd")
    out = _run_cli("rrd", "optimize", str(path), "-o", str(tmp))
    if out.returncode != 0 or not tmp.exists():
        tmp.unlink(missing_ok=True)
        raise RecordingError(f"{path}: rerun rrd optimize could not {purpose} it: {_last_line(out.stderr + out.stdout)}")
    try:
        verify_recording(tmp)
    except RecordingError:
        tmp.unlink(missing_ok=True)
        raise
    os.replace(tmp, path)
    return path


def _recording_chunks(path: str | Path) -> list:
    from rerun.chunk import RrdReader  # needs rerun-sdk[catalog]

    return RrdReader(str(path)).stream().to_chunks()


def read_entities(path: str | Path) -> dict[str, set[int]]:
    """Entity path -> the `step` values it has data at. Static-only entities map to an empty set."""
    found: dict[str, set[int]] = {}
    for chunk in _recording_chunks(path):
        steps = found.setdefault(chunk.entity_path, set())
        if not chunk.is_static and TIMELINE_STEP in chunk.timeline_names:
            steps.update(int(s) for s in chunk.to_record_batch().column(TIMELINE_STEP).to_pylist())
    return found


def read_rows(path: str | Path) -> dict[str, list[tuple]]:
    """Entity path -> its rows as sorted, comparable tuples (row ids left out, which are random).

    Chunk boundaries depend on when the batcher flushed, so rows are compared, not chunks.
    """
    return _rows_of(_recording_chunks(path))


def _rows_of(chunks: Sequence) -> dict[str, list[tuple]]:
    rows: dict[str, list[tuple]] = {}
    for chunk in chunks:
        batch = chunk.to_record_batch()
        columns = [n for n in batch.schema.names if "RowId" not in n]
        for row in batch.select(columns).to_pylist():
            rows.setdefault(chunk.entity_path, []).append(tuple(sorted((k, repr(v)) for k, v in row.items() if v is not None)))
    return {k: sorted(v) for k, v in rows.items()}


def read_properties(path: str | Path) -> dict[str, dict[str, Any]]:
    """The recording properties of an .rrd: property name -> {field: value} (``recording`` holds
    the recording name)."""
    props: dict[str, dict[str, Any]] = {}
    for chunk in _recording_chunks(path):
        if not chunk.entity_path.startswith("/__properties"):
            continue
        name = chunk.entity_path.removeprefix("/__properties").strip("/") or "recording"
        for row in chunk.to_record_batch().to_pylist():
            for k, v in row.items():
                if "RowId" in k or v is None:
                    continue
                value = v[0] if isinstance(v, list) and len(v) == 1 else v
                props.setdefault(name, {})[k.removeprefix(f"{name}.")] = value
    return props


def read_stores(path: str | Path) -> dict[str, dict[str, list[tuple]]]:
    """Recording id -> entity path -> rows (as :func:`read_rows`), for a file holding several
    recordings (e.g. what a viewer or server received from a whole session)."""
    reader = _reader(path)
    return {store.recording_id: _rows_of(reader.stream(store=store).to_chunks()) for store in reader.recordings()}


def blueprint_count(path: str | Path) -> int:
    """How many blueprint stores an `.rrd`/`.rbl` file holds."""
    return len(_reader(path).blueprints())


def _reader(path: str | Path):
    """An `RrdReader`; a file without footer (what a `--save` server writes) is read whole, quietly."""
    import warnings

    from rerun.chunk import RrdReader

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="RRD file has no footer")
        return RrdReader(str(path))
