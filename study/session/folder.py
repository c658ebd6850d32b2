"""A session's output folder: which folder a session may write into, what --fresh removes, the
manifest (session.json), the models check before any participant, and the assembled results.

Nothing here trains: a missing or stale model is a one-sentence UserError naming the command
that trains it.
"""

from __future__ import annotations

import csv
import io
import json
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from enum import Enum
from pathlib import Path

from leapt.nets import native_bf16
from leapt.train import code_version
from study import outputs, results
from study.errors import Stopped, UserError
from study.manifest import FILE as MANIFEST
from study.manifest import ParticipantEntry, SessionManifest
from study.names import display
from study.session.design import manifest_entries
from study.session.integrity import check_parts, check_same_config, protocol_difference, refusal
from study.session.loaded_models import check_models, model_file_checksums
from study.session.protocol.load import Protocol, id_problem
from study.tasks import study_task_names

SESSION_FILES = ("results.csv", "trials.csv", "trials.json", "timing.json", "report.md", "report.html")
PART_SUFFIXES = (".csv", ".trials.csv", ".done")  # parts/<id><suffix>: a participant's files


def _read_manifest(path: Path) -> dict:
    """An existing session.json, or a UserError saying why it cannot be used."""
    try:
        old = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise UserError(f"{path}: cannot be read as a session manifest ({type(err).__name__}); nothing "
                        "was changed; move the folder aside or choose another --out") from None
    if not isinstance(old, dict):
        raise UserError(f"{path}: is not a session manifest (not a JSON object); nothing was changed; "
                        "move the folder aside or choose another --out")
    return old


def check_out_folder(protocol: Protocol, out: Path, fresh: bool) -> dict | None:
    """Refuse an output folder this session must not write into; returns the earlier session's
    manifest there (None for a new or empty folder). Changes nothing.

    A folder with files but no session.json is not a session folder, with or without --fresh;
    one holding another study is refused; one holding another protocol of this study (or an edited
    one) needs --fresh (study.session.integrity names the checksums).
    """
    outputs.check_output_dir(out, "--out")
    manifest_path = out / MANIFEST
    if not manifest_path.is_file():
        others = sorted(p.name for p in out.iterdir() if p.name != f"{MANIFEST}.tmp") if out.is_dir() else []
        if others:
            shown = ", ".join(others[:3]) + (", ..." if len(others) > 3 else "")
            raise UserError(f"{out}: holds files ({shown}) but no session.json, so it is no session folder of "
                            f"study {protocol.study!r}; nothing was changed; choose an empty or new --out")
        return None
    old = _read_manifest(manifest_path)
    if old.get("study") != protocol.study:
        raise UserError(f"{manifest_path}: holds a session of study {old.get('study')!r}, not {protocol.study!r}; "
                        "nothing was changed; choose another --out")
    differs = protocol_difference(old, protocol)
    if not fresh and differs:
        raise refusal(out, [differs])
    return old


def clear_previous_session(out: Path, old: dict) -> None:
    """--fresh: remove exactly the files the earlier session (manifest `old`) wrote in `out`:
    its participants' parts and recordings, results, timing and report. Anything else stays."""
    people = old.get("participants") if isinstance(old.get("participants"), list) else []
    ids = [p.get("id") for p in people if isinstance(p, dict)]
    ids = [i for i in ids if isinstance(i, str) and id_problem(i) is None]
    tasks = [t for t in old.get("tasks", []) if t in study_task_names()] if isinstance(old.get("tasks"), list) else []
    names = [*(f"parts/{i}{ext}{tmp}" for i in ids for ext in PART_SUFFIXES for tmp in ("", ".tmp")),
             *(f"{i}.rrd" for i in ids), *SESSION_FILES, *(f"{n}.tmp" for n in SESSION_FILES),
             *(f"figures/{t}_{kind}.{ext}" for t in tasks for kind in ("box", "kl_steps") for ext in ("png", "svg"))]
    for name in names:
        (out / name).unlink(missing_ok=True)
    for sub in ("parts", "figures"):
        if (out / sub).is_dir() and not any((out / sub).iterdir()):
            (out / sub).rmdir()


def remove_unfinished(protocol: Protocol, out: Path) -> None:
    """After a stop: the temporary files an interrupted atomic write may leave, and the recordings
    of participants that did not finish (a stopped worker cannot remove its own; a rerun
    rebuilds them)."""
    names = [*(f"parts/{s.id}{ext}.tmp" for s in protocol.participants for ext in PART_SUFFIXES),
             *(f"{n}.tmp" for n in (MANIFEST, *SESSION_FILES)),
             *(f"{s.id}.rrd" for s in protocol.participants if not (out / "parts" / f"{s.id}.done").exists())]
    for name in names:
        (out / name).unlink(missing_ok=True)


@contextmanager
def clean_stop(protocol: Protocol, out: Path) -> Iterator[None]:
    """Ctrl-C (SIGINT) and SIGTERM stop the session cleanly: workers are stopped, temporary
    files removed, finished participants kept, and one sentence says how to resume.

    The handlers note the signal: one that lands inside a C call can reach us wrapped in another
    exception (ctypes turns it into an `ArgumentError` while converting an argument, e.g. in EGL's
    make_current), which is still this stop, not a crash."""
    received: list[int] = []

    def on_signal(signum: int, frame: object) -> None:
        received.append(signum)
        raise Stopped("stopped", signum)

    main = threading.current_thread() is threading.main_thread()
    # a SIGINT the process was started to ignore (nohup, a background job) stays ignored
    stops = [sig for sig in (signal.SIGINT, signal.SIGTERM) if signal.getsignal(sig) is not signal.SIG_IGN]
    previous = {sig: signal.signal(sig, on_signal) for sig in stops} if main else {}
    resumed = (out / MANIFEST).is_file()
    try:
        yield
    except BaseException as err:
        if not isinstance(err, KeyboardInterrupt) and not received:
            raise
        signum = received[0] if received else getattr(err, "signum", signal.SIGINT)
        remove_unfinished(protocol, out)
        if not resumed and not (out / MANIFEST).is_file():  # stopped while the models were checked
            raise Stopped(f"stopped by {signal.Signals(signum).name} before the session started: nothing was "
                          f"written to {out}; run the same command again to start it", signum) from None
        done = sum((out / "parts" / f"{s.id}.done").exists() for s in protocol.participants)
        raise Stopped(f"stopped by {signal.Signals(signum).name}: {done} of {len(protocol.participants)} "
                      f"participant(s) finished and kept in {out}; run the same command again to resume",
                      signum) from None
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _manifest(protocol: Protocol, checksums: dict, files: dict, seed: int | None) -> SessionManifest:
    """What this run's rows depend on; `seed` is the --seed override (None: the protocol's)."""
    return SessionManifest(
        study=protocol.study, protocol_file=str(protocol.path), protocol_sha256=protocol.sha256,
        protocol=protocol.raw, code_version=code_version(), tasks=list(protocol.tasks),
        methods=list(protocol.methods), episodes_per_task=protocol.episodes_per_task,
        particles=protocol.particles, seed=protocol.seed if seed is None else seed,
        overrides={} if seed is None else {"seed": seed}, counterbalance=protocol.counterbalance, dv=results.DV,
        measures=list(results.MEASURE_NAMES), model_preset=protocol.preset, checkpoints=checksums, model_files=files,
        participants=[ParticipantEntry(s.id, "replay" if s.kind == "keylog" else s.kind, protocol.task_order(i), s.seed,
                                       None if protocol.record == "none" else f"{s.id}.rrd")
                      for i, s in enumerate(protocol.participants)],
        record=protocol.record,
        autocast="bf16" if native_bf16() else "fp32",  # the live beliefs' arithmetic (leapt.nets.native_bf16)
        created=time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        design=manifest_entries(protocol),  # conditions, condition orders, human poses (query designs only)
    )


class _Unread(Enum):
    """`prepare`'s default for `old`: the caller has not read the folder's manifest yet."""

    UNREAD = "unread"


def prepare(protocol: Protocol, out: Path, fresh: bool = False, checkpoints: Path = Path("models/pilot"),
            old: dict | None | _Unread = _Unread.UNREAD, seed: int | None = None) -> bool:
    """Check the models (before touching the output folder), then the folder, and write the
    session manifest; a resume must compute as the session it resumes did (else one sentence,
    before anything changes). Nothing is trained here. Returns whether the live beliefs autocast
    to bf16: as this CPU allows for a new session, as session.json says for a resumed one (so that
    it reproduces the rows it already wrote). `old`: what `check_out_folder` returned, when the
    caller has checked the folder already; `seed`: the --seed override."""
    checksums = check_models(protocol, checkpoints)
    if old is _Unread.UNREAD:
        old = check_out_folder(protocol, out, fresh)
    manifest = _manifest(protocol, checksums, model_file_checksums(protocol, checkpoints), seed)
    if old is not None and not fresh:
        check_same_config(out, old, manifest)
        (out / f"{MANIFEST}.tmp").unlink(missing_ok=True)
        return old.get("autocast", "bf16") == "bf16"  # sessions before the field always autocast
    if old is not None:
        clear_previous_session(out, old)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{MANIFEST}.tmp").unlink(missing_ok=True)
    manifest.write(out)
    return manifest.autocast == "bf16"


def _concatenate(out: Path, protocol: Protocol, suffix: str) -> str:
    """The participants' parts `parts/<id><suffix>`, in protocol order, as one table's text."""
    header, body = None, []
    for spec in protocol.participants:
        text = (out / "parts" / f"{spec.id}{suffix}").read_text(encoding="utf-8")
        first, _, rest = text.partition("\n")
        header = header or first
        body.append(rest)
    return header + "\n" + "".join(body)


def trial_levels(protocol: Protocol, text: str) -> dict[str, dict[str, str]]:
    """The levels trials.json describes: the tasks, the robot-policy conditions, the human's
    poses met in the table, and the two booleans."""
    rows = list(csv.DictReader(io.StringIO(text)))
    conditions = {c.id: c.label for i in range(len(protocol.participants)) for c in protocol.condition_order(i)}
    poses = sorted({r["human_pose"] for r in rows})
    return {"task": {t: display(t) for t in protocol.tasks},
            "condition": {c: f"robot policy: {label}" for c, label in conditions.items()},
            "human_pose": {p: "the task's default pose" if p == "default" else f"the task's pose {p!r}" for p in poses},
            "agree": {"True": "the answer is the honest answer", "False": "it is not (a wrong or coarse answer)"},
            "practice": {"True": "a practice exchange", "False": "an exchange of the study proper"}}


def assemble_results(protocol: Protocol, out: Path) -> Path:
    """Concatenate the participants' rows, in protocol order, into `results.csv` and their
    exchanges into `trials.csv` (with its data dictionary `trials.json`), once every part
    matches the checksums in its marker."""
    check_parts(protocol, out)
    trials = _concatenate(out, protocol, ".trials.csv")
    sidecar = results.sidecar(results.TRIAL_FIELDS, trial_levels(protocol, trials))
    outputs.atomic_write(out / "trials.csv", trials)
    outputs.atomic_write(out / "trials.json", json.dumps(sidecar, indent=2, ensure_ascii=False) + "\n")
    outputs.atomic_write(out / "results.csv", _concatenate(out, protocol, ".csv"))
    return out / "results.csv"
