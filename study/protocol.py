"""Study protocols: a TOML file naming the study's tasks, methods, participants and seeds.

Everything is validated before any work starts; every error names the file, the key and the fix
and reaches the user as a :class:`study.errors.UserError` (exit code 2).
"""

from __future__ import annotations

import hashlib
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from study.errors import UserError

STUDY_TASKS = ("fetch_tool", "table_assembly")
METHODS = ("leapt_transformer", "leapt_gru", "baseline_s", "baseline_d")
PRESETS = ("pilot", "paper")
SCRIPTED_KEYS = {"seed", "rt_median", "rt_sigma", "rt_min", "coarse_rate", "error_rate"}


@dataclass(frozen=True)
class ParticipantSpec:
    """One participant: scripted (with parameters) or a key log per task to replay."""

    id: str
    kind: str  # "scripted" | "keylog"
    seed: int
    params: dict[str, float] = field(default_factory=dict)
    keylogs: dict[str, Path] = field(default_factory=dict)


@dataclass(frozen=True)
class Protocol:
    """A validated protocol."""

    path: Path
    sha256: str
    study: str
    description: str
    seed: int
    tasks: tuple[str, ...]
    methods: tuple[str, ...]
    episodes_per_task: int
    particles: int
    counterbalance: str
    preset: str
    robot: dict[str, dict[str, Any]]
    participants: tuple[ParticipantSpec, ...]
    raw: dict

    def task_order(self, index: int) -> list[str]:
        """Task order of the participant at `index`: rows of a cyclic Latin square."""
        if self.counterbalance == "none":
            return list(self.tasks)
        k = len(self.tasks)
        return [self.tasks[(index + j) % k] for j in range(k)]

    def episode_seeds(self, participant: ParticipantSpec) -> list[int]:
        """Task seeds of a participant's episodes (the key-log convention of study.dialogue)."""
        from study.dialogue import episode_seed

        return [episode_seed(participant.seed, e) for e in range(self.episodes_per_task)]


class _Checker:
    """Collects the protocol file's name into every message."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def fail(self, key: str, problem: str, fix: str) -> UserError:
        return UserError(f"{self.path}: [{key}] {problem}; {fix}")

    def get(self, table: dict, key: str, where: str, kind: type | tuple[type, ...], required: bool = True,
            default: Any = None) -> Any:
        if key not in table:
            if required:
                raise self.fail(f"{where}.{key}".strip("."), "is missing", f"add `{key} = ...`")
            return default
        value = table[key]
        ok = isinstance(value, kind) and not (kind is int and isinstance(value, bool))
        if not ok:
            names = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
            raise self.fail(f"{where}.{key}".strip("."), f"must be {names}, got {type(value).__name__} {value!r}",
                            "fix its type")
        return value

    def no_unknown(self, table: dict, allowed: set[str], where: str) -> None:
        for key in table:
            if key not in allowed:
                raise self.fail(f"{where}.{key}".strip("."), "is not a known key",
                                f"remove it or use one of {sorted(allowed)}")


def load_protocol(path: str | Path) -> Protocol:
    """Read and validate a protocol file."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as err:
        raise UserError(f"{path}: cannot read the protocol ({err.strerror}); check the path") from None
    try:
        raw = tomllib.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
        raise UserError(f"{path}: not valid TOML ({err}); fix the syntax") from None
    c = _Checker(path)
    c.no_unknown(raw, {"study", "robot", "participants"}, "")
    st = c.get(raw, "study", "", dict)
    c.no_unknown(st, {"id", "description", "seed", "tasks", "methods", "episodes_per_task", "particles",
                      "counterbalance", "model_preset"}, "study")
    study_id = c.get(st, "id", "study", str)
    if not study_id or any(ch in study_id for ch in "/\\ "):
        raise c.fail("study.id", f"{study_id!r} is not a usable folder name", "use letters, digits, - and _")
    tasks = tuple(c.get(st, "tasks", "study", list))
    for t in tasks:
        if t not in STUDY_TASKS:
            raise c.fail("study.tasks", f"unknown task {t!r}", f"use tasks from {list(STUDY_TASKS)}")
    if not tasks or len(set(tasks)) != len(tasks):
        raise c.fail("study.tasks", "must list at least one task, each once", "fix the list")
    methods = tuple(c.get(st, "methods", "study", list, required=False, default=list(METHODS)))
    for m in methods:
        if m not in METHODS:
            raise c.fail("study.methods", f"unknown method {m!r}", f"use methods from {list(METHODS)}")
    if len(methods) < 2 or len(set(methods)) != len(methods):
        raise c.fail("study.methods", "needs at least two distinct methods to compare", "fix the list")
    episodes = c.get(st, "episodes_per_task", "study", int)
    if episodes <= 0:
        raise c.fail("study.episodes_per_task", f"must be > 0, got {episodes}", "give a positive number")
    particles = c.get(st, "particles", "study", int, required=False, default=32)
    if particles <= 0:
        raise c.fail("study.particles", f"must be > 0, got {particles}", "give a positive number")
    counterbalance = c.get(st, "counterbalance", "study", str, required=False, default="latin_square")
    if counterbalance not in ("latin_square", "none"):
        raise c.fail("study.counterbalance", f"unknown scheme {counterbalance!r}", 'use "latin_square" or "none"')
    preset = c.get(st, "model_preset", "study", str, required=False, default="pilot")
    if preset not in PRESETS:
        raise c.fail("study.model_preset", f"unknown preset {preset!r}", f"use one of {list(PRESETS)}")
    seed = c.get(st, "seed", "study", int, required=False, default=0)
    robot = c.get(raw, "robot", "", dict, required=False, default={})
    c.no_unknown(robot, set(STUDY_TASKS), "robot")
    participants = _participants(c, raw, tasks, path.parent)
    return Protocol(
        path=path, sha256=hashlib.sha256(data).hexdigest(), study=study_id,
        description=c.get(st, "description", "study", str, required=False, default=""),
        seed=seed, tasks=tasks, methods=methods, episodes_per_task=episodes, particles=particles,
        counterbalance=counterbalance, preset=preset, robot={t: dict(robot.get(t, {})) for t in tasks},
        participants=participants, raw=raw,
    )


def _participants(c: _Checker, raw: dict, tasks: tuple[str, ...], base: Path) -> tuple[ParticipantSpec, ...]:
    items = c.get(raw, "participants", "", list)
    if not items:
        raise c.fail("participants", "is empty", "add at least one [[participants]] table")
    out, seen = [], set()
    for i, p in enumerate(items):
        where = f"participants[{i}]"
        if not isinstance(p, dict):
            raise c.fail(where, "must be a table", "write it as [[participants]]")
        c.no_unknown(p, {"id", "kind", "seed", "params", "keylogs"}, where)
        pid = c.get(p, "id", where, str)
        if pid in seen:
            raise c.fail(f"{where}.id", f"duplicate participant id {pid!r}", "give every participant its own id")
        seen.add(pid)
        kind = c.get(p, "kind", where, str)
        seed = c.get(p, "seed", where, int)
        if kind == "scripted":
            params = c.get(p, "params", where, dict, required=False, default={})
            c.no_unknown(params, SCRIPTED_KEYS - {"seed"}, f"{where}.params")
            for k, v in params.items():
                if not isinstance(v, int | float) or isinstance(v, bool):
                    raise c.fail(f"{where}.params.{k}", f"must be a number, got {v!r}", "fix its type")
            out.append(ParticipantSpec(pid, kind, seed, params={k: float(v) for k, v in params.items()}))
        elif kind == "keylog":
            logs = c.get(p, "keylogs", where, dict)
            missing = [t for t in tasks if t not in logs]
            if missing:
                raise c.fail(f"{where}.keylogs", f"has no key log for {missing}", "add one path per study task")
            paths = {}
            for t in tasks:
                rel = logs[t]
                if not isinstance(rel, str):
                    raise c.fail(f"{where}.keylogs.{t}", f"must be a path string, got {rel!r}", "fix its type")
                full = (base / rel) if not Path(rel).is_absolute() else Path(rel)
                if not full.is_file() and (Path.cwd() / rel).is_file():
                    full = Path.cwd() / rel
                if not full.is_file():
                    raise c.fail(f"{where}.keylogs.{t}", f"key log {rel!r} does not exist",
                                 "record one with `leapt-study record` or fix the path")
                paths[t] = full
            out.append(ParticipantSpec(pid, kind, seed, keylogs=paths))
        else:
            raise c.fail(f"{where}.kind", f"unknown kind {kind!r}", 'use "scripted" or "keylog"')
    return tuple(out)
