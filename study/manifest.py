"""The session manifest (`session.json`): one dataclass that the session runner writes and the
report, a resumed session and --fresh read back.

The file is JSON: every field of :class:`SessionManifest` at the top level, the query design's
entries (conditions, condition orders, human poses) beside them. Reading it checks every field
the readers rely on and names the file and field of any problem (a one-sentence UserError).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from study import outputs
from study.errors import UserError

FILE = "session.json"


@dataclass(frozen=True)
class ParticipantEntry:
    """One participant as the manifest lists it."""

    id: str
    kind: str  #: "scripted" or "replay" (a key log)
    task_order: list[str]
    seed: int
    recording: str | None  #: the .rrd file in the folder; None with record = "none"


@dataclass(frozen=True)
class SessionManifest:
    """What a session is: its protocol, models, participants and how it computed."""

    study: str
    protocol_file: str
    protocol_sha256: str
    code_version: str
    tasks: list[str]
    methods: list[str]
    episodes_per_task: int
    dv: str
    participants: list[ParticipantEntry]
    created: str
    protocol: dict = field(default_factory=dict)  #: the protocol file's tables, as read
    particles: int = 0
    seed: int = 0  #: the methods' sampling seed the rows used: the protocol's study.seed or --seed
    overrides: dict = field(default_factory=dict)  #: the command-line options that change rows, as given
    counterbalance: str = "latin_square"
    measures: list[str] = field(default_factory=list)
    model_preset: str = "pilot"
    checkpoints: dict = field(default_factory=dict)  #: per task, the weights' checksums
    model_files: dict = field(default_factory=dict)  #: sha256 of every model file read, by path in --models
    record: str = "full"
    autocast: str = "bf16"  #: the live beliefs' arithmetic; sessions before the field always autocast
    design: dict = field(default_factory=dict)  #: a query design's entries (empty without one)

    def to_dict(self) -> dict[str, Any]:
        """The JSON object, in the order the runner has always written it."""
        d = asdict(self)
        design = d.pop("design")
        order = ("study", "protocol_file", "protocol_sha256", "protocol", "code_version", "tasks", "methods",
                 "episodes_per_task", "particles", "seed", "overrides", "counterbalance", "dv", "measures",
                 "model_preset", "checkpoints", "model_files", "participants", "record", "autocast", "created")
        return {**{k: d[k] for k in order}, **design}

    def write(self, folder: Path) -> Path:
        """Write `folder/session.json` atomically."""
        path = Path(folder) / FILE
        outputs.atomic_write(path, json.dumps(self.to_dict(), indent=2) + "\n")
        return path

    @property
    def query_design(self) -> bool:
        return "conditions" in self.design

    @classmethod
    def read(cls, path: Path) -> SessionManifest:
        """Read and check a manifest; a UserError naming the file and field for any problem."""
        raw = _read_json(Path(path))
        _check_types(raw, REQUIRED, path, "")
        for key in ("tasks", "methods", "participants"):
            if not raw[key]:
                raise _field_error(path, "", key, "a non-empty list")
        people = []
        for i, p in enumerate(raw["participants"]):
            where = f"participants[{i}]."
            _check_types(p, PARTICIPANT_REQUIRED, path, where)
            if p["kind"] not in ("scripted", "replay", "web"):
                raise _field_error(path, where, "kind", "'scripted', 'replay' or 'web'")
            if sorted(p["task_order"]) != sorted(raw["tasks"]):
                raise _field_error(path, where, "task_order", "an ordering of 'tasks'")
            people.append(ParticipantEntry(**{f.name: p.get(f.name) for f in fields(ParticipantEntry)}))
        if len({p.id for p in people}) != len(people):
            raise _field_error(path, "participants[].", "id", "unique")
        known = {f.name for f in fields(cls)} - {"design", "participants"}
        design = {k: v for k, v in raw.items() if k not in known and k != "participants"}
        return cls(**{k: raw[k] for k in known if k in raw}, participants=people, design=design)


#: The fields every reader relies on, and their JSON types.
REQUIRED: dict[str, type | tuple[type, ...]] = {
    "study": str, "protocol_file": str, "protocol_sha256": str, "code_version": str,
    "tasks": list, "methods": list, "episodes_per_task": int, "dv": str,
    "participants": list, "created": str,
}
PARTICIPANT_REQUIRED: dict[str, type | tuple[type, ...]] = {
    "id": str, "kind": str, "task_order": list, "seed": int, "recording": (str, type(None)),  # None: record = "none"
}


def _read_json(path: Path) -> dict:
    if not path.is_file():
        raise UserError(f"{path} is missing; pass a recordings folder written by the session "
                        "runner (session.json + results.csv).")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as err:
        raise UserError(f"{path} is not UTF-8 text (byte {err.start}: {err.reason}); regenerate it "
                        "with `leapt-study run`.") from None
    except json.JSONDecodeError as err:
        raise UserError(f"{path} is not valid JSON ({err}); fix or regenerate it.") from err
    except OSError as err:
        raise UserError(f"{path} cannot be read ({err.strerror}); check its permissions.") from None


def _field_error(path: Path, where: str, key: str, want: str) -> UserError:
    """A UserError naming the manifest file and the field."""
    return UserError(f"{path}: field '{where}{key}' must be {want}; fix the manifest "
                     "(it is written by the session runner).")


def _check_types(obj: Any, spec: dict, path: Path, where: str) -> None:
    """Every key in spec is present with the right type."""
    if not isinstance(obj, dict):
        raise UserError(f"{path}: '{where or 'the top level'}' must be a JSON object.")
    for key, typ in spec.items():
        val = obj.get(key)
        if key not in obj or not isinstance(val, typ) or (typ is int and isinstance(val, bool)):
            raise _field_error(path, where, key, f"a {getattr(typ, '__name__', typ)}"
                               + (" (missing)" if key not in obj else ""))
