"""What a resumed session checks before it adds rows to a folder that holds an earlier session:
that the earlier session computed with the same configuration, and that every participant it
finished is still intact.

- Configuration: session.json records what the rows depend on (the protocol's checksum, the code
  version, the sha256 of every model file, the sampling seed with the command-line options that
  changed it, the autocast). A resume compares them with this run and, on any difference, stops
  before any participant runs with one sentence naming old and new value and the way out
  (`--fresh` or a new `--out`). The autocast is not compared: a resume computes with the one
  session.json names (study.session.folder.prepare), so it cannot differ.
- Finished participants: `parts/<id>.done` holds the sha256 of `parts/<id>.csv`, of
  `parts/<id>.trials.csv` and of `<id>.rrd` (None with record = "none"). A resume checks them; a
  participant whose files do not match is run again from its start, with one line saying so, and
  its damaged files are never merged. `results.csv` and `trials.csv` are assembled only after
  every part matches its marker.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from study import outputs
from study.errors import UserError
from study.manifest import SessionManifest
from study.session.protocol.load import Protocol
from study.trained.shipped import file_sha256

WAY_OUT = ("resuming would mix two configurations in one results.csv, so nothing was run; "
           "pass --fresh to start over or choose a new --out")


def _short(sha: object) -> str:
    return sha[:12] if isinstance(sha, str) else "none"


def refusal(out: Path, differences: list[str]) -> UserError:
    """The one sentence of a resume that would mix configurations."""
    return UserError(f"{out}: cannot resume: its session.json records {', and '.join(differences)}; {WAY_OUT}")


def protocol_difference(old: dict, protocol: Protocol) -> str | None:
    """How the earlier session's protocol checksum differs from this protocol's (None: it does not)."""
    if old.get("protocol_sha256") == protocol.sha256:
        return None
    return (f"protocol sha256 {_short(old.get('protocol_sha256'))} but {protocol.path} has "
            f"{_short(protocol.sha256)} (another protocol or an edited one)")


def config_differences(old: dict, new: SessionManifest) -> list[str]:
    """What the rows of the earlier session (`old`, its session.json) depend on that this run
    (`new`, the manifest it would write) computes differently, one phrase per difference."""
    found = []
    if old.get("code_version") != new.code_version:
        found.append(f"code version {old.get('code_version')} but this run has {new.code_version}")
    files = old.get("model_files")
    if not isinstance(files, dict):
        found.append("no model-file checksums (it was written by an older version)")
    else:
        changed = [rel for rel in sorted({*files, *new.model_files}) if files.get(rel) != new.model_files.get(rel)]
        if changed:
            more = f" (and {len(changed) - 1} more model file(s))" if len(changed) > 1 else ""
            found.append(f"model file {changed[0]} with sha256 {_short(files.get(changed[0]))} but this run "
                         f"has {_short(new.model_files.get(changed[0]))}{more}")
    if old.get("seed") != new.seed:
        source = f"--seed {new.seed}" if "seed" in new.overrides else "the protocol's study.seed"
        found.append(f"seed {old.get('seed')} but this run has seed {new.seed} ({source})")
    return found


def check_same_config(out: Path, old: dict, new: SessionManifest) -> None:
    """Refuse, with one sentence, a resume whose rows would be computed differently."""
    found = config_differences(old, new)
    if found:
        raise refusal(out, found)


# ---- the finished participants ------------------------------------------------------------------
def trials_part(out: Path, participant: str) -> Path:
    """A participant's part of trials.csv (one row per exchange)."""
    return out / "parts" / f"{participant}.trials.csv"


def _sha256(path: Path) -> str | None:
    """A file's sha256; None when it is missing or cannot be read."""
    try:
        return file_sha256(path) if path.is_file() else None
    except OSError:
        return None


def write_marker(done: Path, participant: str, episodes: int, part: Path, trials: Path,
                 recording: Path | None) -> None:
    """Mark a participant finished: its marker holds the sha256 of its parts (results and
    trials) and of its recording."""
    marker = {"participant": participant, "episodes": episodes, "part_sha256": file_sha256(part),
              "trials_sha256": file_sha256(trials),
              "recording_sha256": None if recording is None else file_sha256(recording)}
    outputs.atomic_write(done, json.dumps(marker) + "\n")


def _read_marker(done: Path, record: bool) -> dict | None:
    """A marker with its checksums; None for one that is unreadable or holds none."""
    try:
        marker = json.loads(done.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    if not isinstance(marker, dict) or not all(isinstance(marker.get(k), str)
                                               for k in ("part_sha256", "trials_sha256")):
        return None
    if record and not isinstance(marker.get("recording_sha256"), str):
        return None
    return marker


def _checked_files(out: Path, participant: str, marker: dict, record: bool) -> list[tuple[Path, str]]:
    """The files a marker holds checksums of, each with its sha256 there (the recording: with `record`)."""
    files = [(out / "parts" / f"{participant}.csv", marker["part_sha256"]),
             (trials_part(out, participant), marker["trials_sha256"])]
    if record:
        files.append((out / f"{participant}.rrd", marker["recording_sha256"]))
    return files


def damage(protocol: Protocol, out: Path, participant: str) -> list[str]:
    """What does not match a finished participant's marker, one phrase per file (empty: intact)."""
    done = out / "parts" / f"{participant}.done"
    record = protocol.record != "none"
    marker = _read_marker(done, record)
    if marker is None:
        return [f"{done}: holds no checksums of the part and recording (damaged, or written by an older version)"]
    found = []
    for path, want in _checked_files(out, participant, marker, record):
        got = _sha256(path)
        if got != want:
            found.append(f"{path}: " + ("is missing or cannot be read" if got is None
                                        else f"does not match the sha256 in {done} (cut short or edited)"))
    return found


def finished_participants(protocol: Protocol, out: Path) -> list[bool]:
    """Which participants are finished and intact, in protocol order. A finished one whose part or
    recording does not match its marker gets one line on stderr and loses its files, so that it
    runs again from its start (its part is removed before its marker: a stop in between leaves a
    marker without a part, which the next resume finds again)."""
    finished = []
    for spec in protocol.participants:
        done = out / "parts" / f"{spec.id}.done"
        found = damage(protocol, out, spec.id) if done.exists() else None
        if found:
            print(f"{'; '.join(found)}; participant {spec.id} will be run again", file=sys.stderr, flush=True)
            for path in (out / "parts" / f"{spec.id}.csv", trials_part(out, spec.id), out / f"{spec.id}.rrd", done):
                if not path.is_dir():
                    path.unlink(missing_ok=True)
        finished.append(found == [])
    return finished


def check_parts(protocol: Protocol, out: Path) -> None:
    """Before results.csv and trials.csv are assembled: every participant's parts match its
    marker, else one sentence and neither table."""
    for spec in protocol.participants:
        done = out / "parts" / f"{spec.id}.done"
        marker = _read_marker(done, record=False)
        if marker is None:
            problem = f"{done}: is missing or holds no checksums"
        else:
            bad = next((path for path, want in _checked_files(out, spec.id, marker, record=False)
                        if _sha256(path) != want), None)
            if bad is None:
                continue
            problem = f"{bad}: does not match the sha256 in {done} (missing, cut short or edited)"
        raise UserError(f"{problem}, so results.csv was not written; run the same command again to run "
                        f"{spec.id} again")
