"""Study protocols: a TOML file naming the study's tasks, methods, participants and seeds.

Everything is validated before any work starts; every error names the file, the key and the fix
and reaches the user as a :class:`study.errors.UserError` (exit code 2).
"""

from __future__ import annotations

import hashlib
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from study.errors import UserError

STUDY_TASKS = ("fetch_tool", "table_assembly")
METHODS = ("leapt_transformer", "leapt_gru", "baseline_s", "baseline_d")
PRESETS = ("pilot", "paper")
SCRIPTED_KEYS = {"seed", "rt_median", "rt_sigma", "rt_min", "coarse_rate", "error_rate"}
# Allowed range (inclusive unless noted) of each scripted parameter: (low, high, low_open).
PARAM_RANGES: dict[str, tuple[float, float, bool]] = {
    "error_rate": (0.0, 1.0, False), "coarse_rate": (0.0, 1.0, False),
    "rt_median": (0.0, 3600.0, True), "rt_sigma": (0.0, 3.0, False), "rt_min": (0.0, 3600.0, False),
}
FETCH_QUERIES = ("colour", "type", "which")  # what the Fetch-Tool robot may ask (study.robot)
ROBOT_OPTIONS = {"fetch_tool": {"order"}, "table_assembly": set()}
MAX_SEED = 2**32 - 1
MAX_EPISODES = 1000
MAX_PARTICLES = 1024
ID_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
ID_RULE = "1-64 characters: letters, digits, '_', '.' or '-', starting with a letter or digit"


def id_problem(value: str) -> str | None:
    """Why `value` cannot be a study or participant id (it names files and folders), or None."""
    if value in (".", "..") or not ID_PATTERN.fullmatch(value):
        return f"{value!r} is not a usable id (it names files); use {ID_RULE}"
    return None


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
        if not ok and kind is int and isinstance(value, float):
            raise self.fail(f"{where}.{key}".strip("."), f"must be a whole number, got {value!r}",
                            "write it without a decimal point or exponent")
        if not ok:
            names = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
            raise self.fail(f"{where}.{key}".strip("."), f"must be {names}, got {type(value).__name__} {value!r}",
                            "fix its type")
        return value

    def int_in(self, table: dict, key: str, where: str, low: int, high: int, required: bool = True,
               default: int | None = None) -> int:
        """An int within [low, high]."""
        value = self.get(table, key, where, int, required=required, default=default)
        if not low <= value <= high:
            raise self.fail(f"{where}.{key}".strip("."), f"must be within {low}..{high}, got {value}",
                            f"give a number from {low} to {high}")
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
    if (problem := id_problem(study_id)) is not None:
        raise c.fail("study.id", problem.split("; ")[0], problem.split("; ")[1])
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
    if episodes > MAX_EPISODES:
        raise c.fail("study.episodes_per_task", f"must be at most {MAX_EPISODES}, got {episodes}",
                     "give at most that, or split a larger study into several protocols")
    particles = c.get(st, "particles", "study", int, required=False, default=32)
    if particles <= 0:
        raise c.fail("study.particles", f"must be > 0, got {particles}", "give a positive number")
    if particles > MAX_PARTICLES:
        raise c.fail("study.particles", f"must be at most {MAX_PARTICLES}, got {particles}",
                     "the paper uses 32; give a number up to that limit")
    counterbalance = c.get(st, "counterbalance", "study", str, required=False, default="latin_square")
    if counterbalance not in ("latin_square", "none"):
        raise c.fail("study.counterbalance", f"unknown scheme {counterbalance!r}", 'use "latin_square" or "none"')
    preset = c.get(st, "model_preset", "study", str, required=False, default="pilot")
    if preset not in PRESETS:
        raise c.fail("study.model_preset", f"unknown preset {preset!r}", f"use one of {list(PRESETS)}")
    seed = c.int_in(st, "seed", "study", 0, MAX_SEED, required=False, default=0)
    robot = _robot(c, raw)
    participants = _participants(c, raw, tasks, path.parent)
    return Protocol(
        path=path, sha256=hashlib.sha256(data).hexdigest(), study=study_id,
        description=c.get(st, "description", "study", str, required=False, default=""),
        seed=seed, tasks=tasks, methods=methods, episodes_per_task=episodes, particles=particles,
        counterbalance=counterbalance, preset=preset, robot={t: robot.get(t, {}) for t in tasks},
        participants=participants, raw=raw,
    )


def _robot(c: _Checker, raw: dict) -> dict[str, dict[str, Any]]:
    """The robot policy options per task (see study.robot.make_policy), checked."""
    robot = c.get(raw, "robot", "", dict, required=False, default={})
    c.no_unknown(robot, set(STUDY_TASKS), "robot")
    out: dict[str, dict[str, Any]] = {}
    for task, opts in robot.items():
        where = f"robot.{task}"
        if not isinstance(opts, dict):
            raise c.fail(where, f"must be a table of policy options, got {type(opts).__name__} {opts!r}",
                         f"write it as [robot.{task}]" + (" with `order = [...]`" if ROBOT_OPTIONS[task] else ""))
        allowed = ROBOT_OPTIONS[task]
        for key in opts:
            if key not in allowed:
                fix = f"use one of {sorted(allowed)}" if allowed else f"remove it ({task} has no policy options)"
                raise c.fail(f"{where}.{key}", "is not a known policy option", fix)
        if "order" in opts:
            order = opts["order"]
            ok = isinstance(order, list) and order and all(isinstance(q, str) for q in order)
            if not ok or len(set(order)) != len(order) or any(q not in FETCH_QUERIES for q in order):
                raise c.fail(f"{where}.order", f"must be a list of distinct queries from {list(FETCH_QUERIES)}, "
                             f"got {order!r}", 'use e.g. order = ["colour", "type"]')
        out[task] = dict(opts)
    return out


def _number(c: _Checker, key: str, v: Any) -> float:
    """A scripted parameter: a finite number within PARAM_RANGES[name]."""
    name = key.rsplit(".", 1)[1]
    if not isinstance(v, int | float) or isinstance(v, bool):
        raise c.fail(key, f"must be a number, got {v!r}", "fix its type")
    low, high, low_open = PARAM_RANGES[name]
    x = float(v)
    if not math.isfinite(x) or x > high or x < low or (low_open and x == low):
        span = f"{'(' if low_open else '['}{low:g}, {high:g}]"
        raise c.fail(key, f"must be a finite number within {span}, got {v!r}", "give a value in that range")
    return x


PARTICIPANT_KEYS = {"scripted": {"id", "kind", "seed", "params"}, "keylog": {"id", "kind", "seed", "keylogs"}}


def _participants(c: _Checker, raw: dict, tasks: tuple[str, ...], base: Path) -> tuple[ParticipantSpec, ...]:
    items = c.get(raw, "participants", "", list)
    if not items:
        raise c.fail("participants", "is empty", "add at least one [[participants]] table")
    out, seen = [], set()
    for i, p in enumerate(items):
        where = f"participants[{i}]"
        if not isinstance(p, dict):
            raise c.fail(where, "must be a table", "write it as [[participants]]")
        c.no_unknown(p, set().union(*PARTICIPANT_KEYS.values()), where)
        pid = c.get(p, "id", where, str)
        if (problem := id_problem(pid)) is not None:
            raise c.fail(f"{where}.id", problem.split("; ")[0], problem.split("; ")[1])
        if pid in seen:
            raise c.fail(f"{where}.id", f"duplicate participant id {pid!r}", "give every participant its own id")
        seen.add(pid)
        kind = c.get(p, "kind", where, str)
        if kind not in PARTICIPANT_KEYS:
            raise c.fail(f"{where}.kind", f"unknown kind {kind!r}", 'use "scripted" or "keylog"')
        for key in sorted(p.keys() - PARTICIPANT_KEYS[kind]):
            other = next(k for k, keys in PARTICIPANT_KEYS.items() if key in keys)
            raise c.fail(f"{where}.{key}", f"is only used by kind = {other!r} participants, this one is {kind!r}",
                         f"remove it or change kind to {other!r}")
        seed = c.int_in(p, "seed", where, 0, MAX_SEED)
        if kind == "scripted":
            params = c.get(p, "params", where, dict, required=False, default={})
            c.no_unknown(params, SCRIPTED_KEYS - {"seed"}, f"{where}.params")
            values = {k: _number(c, f"{where}.params.{k}", v) for k, v in params.items()}
            out.append(ParticipantSpec(pid, kind, seed, params=values))
        else:
            out.append(ParticipantSpec(pid, kind, seed, keylogs=_keylog_paths(c, p, where, tasks, base)))
    return tuple(out)


def _keylog_paths(c: _Checker, p: dict, where: str, tasks: tuple[str, ...], base: Path) -> dict[str, Path]:
    """One existing key-log file per study task (relative paths: from the protocol's folder, then
    from the working directory)."""
    logs = c.get(p, "keylogs", where, dict)
    missing = [t for t in tasks if t not in logs]
    if missing:
        raise c.fail(f"{where}.keylogs", f"has no key log for {missing}", "add one path per study task")
    extra = sorted(set(logs) - set(tasks))
    if extra:
        raise c.fail(f"{where}.keylogs.{extra[0]}", f"is not a task of this study {list(tasks)}",
                     "remove it or add the task to study.tasks")
    paths = {}
    for t in tasks:
        rel = logs[t]
        if not isinstance(rel, str) or not rel or "\0" in rel:
            raise c.fail(f"{where}.keylogs.{t}", f"must be a path string, got {rel!r}", "fix its type")
        full = (base / rel) if not Path(rel).is_absolute() else Path(rel)
        if not full.exists() and (Path.cwd() / rel).exists():
            full = Path.cwd() / rel
        if full.is_dir():
            raise c.fail(f"{where}.keylogs.{t}", f"{rel!r} is a folder, not a key-log file",
                         "give the path of the .jsonl file inside it")
        if not full.is_file():
            raise c.fail(f"{where}.keylogs.{t}", f"key log {rel!r} does not exist",
                         "record one with `leapt-study record` or fix the path")
        paths[t] = full
    return paths
