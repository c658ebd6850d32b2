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

import numpy as np

from study import names
from study.errors import UserError

METHODS = names.METHODS
PRESETS = ("pilot", "paper")
SCRIPTED_KEYS = {"seed", "rt_median", "rt_sigma", "rt_min", "coarse_rate", "error_rate"}
# Allowed range (inclusive unless noted) of each scripted parameter: (low, high, low_open).
PARAM_RANGES: dict[str, tuple[float, float, bool]] = {
    "error_rate": (0.0, 1.0, False), "coarse_rate": (0.0, 1.0, False),
    "rt_median": (0.0, 3600.0, True), "rt_sigma": (0.0, 3.0, False), "rt_min": (0.0, 3600.0, False),
}
ROBOT_POLICIES = ("scripted", "information_gain")  # study.session.query_policy
#: Options of every study task's [robot.<task>] table; a task adds its scripted policy's own
#: parameters (`Task.policy_params`, checked by `Task.policy_param_problem`).
GENERIC_POLICY_OPTIONS = ("policy", "query_cost", "belief")
INFORMATION_GAIN_ONLY = {"query_cost": "information_gain", "belief": "information_gain"}
MAX_QUERY_COST = 100.0  # nats


def study_tasks() -> tuple[str, ...]:
    """The registered study tasks (`study.tasks.study_task_names`)."""
    from study.tasks import study_task_names

    return study_task_names()


def _task(name: str):
    from study.tasks import task_class

    return task_class(name)


def robot_options(task: str) -> set[str]:
    """The keys a [robot.<task>] table may hold."""
    return {*GENERIC_POLICY_OPTIONS, *_task(task).policy_params}


def policy_only(task_params: set[str]) -> dict[str, str]:
    """Which policy each option belongs to: a task's own parameters to the scripted one."""
    return {**{k: "scripted" for k in task_params}, **INFORMATION_GAIN_ONLY}


def _all_policy_params() -> set[str]:
    return {k for t in study_tasks() for k in _task(t).policy_params}


def task_poses(task: str) -> tuple[str, ...]:
    """The named human poses of a study task (`Task.human_poses`)."""
    return tuple(_task(task).human_poses)
MAX_SEED = 2**32 - 1
MAX_EPISODES = 1000
MAX_PARTICLES = 1024
#: What a session records per participant: everything; the dialogue, beliefs and KL without the
#: image streams; or no .rrd at all (results.csv only), for large simulated studies (docs/SCALE.md).
RECORD_MODES = ("full", "beliefs", "none")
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
class Condition:
    """One level of the robot-policy factor: an id and the policy options of every task."""

    id: str
    options: dict[str, dict[str, Any]]

    @property
    def label(self) -> str:
        """`policy` or `policy (belief)` of the first task, for manifests and reports."""
        opts = next(iter(self.options.values()), {})
        policy = opts.get("policy", "scripted")
        return f"{policy} ({opts.get('belief', 'bayes')})" if policy == "information_gain" else policy


@dataclass(frozen=True)
class EpisodePlan:
    """One episode of a participant in one task: its index in the results (`episode`), the index
    the participant's answers are seeded with (`prompt_episode`), the task seed, the condition and
    the human's pose (None: the task's default)."""

    episode: int
    prompt_episode: int
    seed: int
    condition: Condition
    pose: str | None


def williams_orders(k: int) -> list[list[int]]:
    """Rows of a Williams design over k conditions (balanced for first-order carry-over): k rows
    for even k, 2k (the square and its mirror) for odd k."""
    first, lo, hi = [0], 1, k - 1
    while len(first) < k:
        first.append(lo)
        lo += 1
        if len(first) < k:
            first.append(hi)
            hi -= 1
    rows = [[(c + r) % k for c in first] for r in range(k)]
    return rows + [row[::-1] for row in rows] if k % 2 else rows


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
    conditions: tuple[Condition, ...] = ()  # the robot-policy factor ([[robot.conditions]]); () = none
    human_poses: dict[str, tuple[str, ...]] = field(default_factory=dict)  # [human_poses], cycled per episode
    record: str = "full"  # RECORD_MODES

    @property
    def query_design(self) -> bool:
        """Whether the protocol uses query policies, policy conditions or varied human poses (its
        results then carry `condition` and `human_pose` columns and the per-episode measures)."""
        return bool(self.conditions or self.human_poses
                    or any(o.get("policy", "scripted") != "scripted" for o in self.robot.values()))

    def condition_order(self, index: int) -> list[Condition]:
        """The conditions in the order the participant at `index` meets them: rows of a Williams
        design (counterbalance = "latin_square") or as listed; one implicit condition without
        [[robot.conditions]]."""
        if not self.conditions:
            label = Condition("", dict(self.robot)).label
            return [Condition(label.split(" ")[0], dict(self.robot))]
        if self.counterbalance == "none":
            return list(self.conditions)
        rows = williams_orders(len(self.conditions))
        return [self.conditions[i] for i in rows[index % len(rows)]]

    def episode_plan(self, index: int, task: str) -> list[EpisodePlan]:
        """The episodes of participant `index` in `task`: per condition (in its order) the
        protocol's episodes with the same task seeds (matched hidden states across conditions);
        the human's pose cycles through [human_poses] per episode, shifted by the participant."""
        spec = self.participants[index]
        seeds = self.episode_seeds(spec)
        poses = self.human_poses.get(task, ())
        out = []
        for c, cond in enumerate(self.condition_order(index)):
            for e, seed in enumerate(seeds):
                pose = poses[(e + index) % len(poses)] if poses else None
                out.append(EpisodePlan(c * len(seeds) + e, e, seed, cond, pose))
        return out

    def task_order(self, index: int) -> list[str]:
        """Task order of the participant at `index`: rows of a cyclic Latin square."""
        if self.counterbalance == "none":
            return list(self.tasks)
        k = len(self.tasks)
        return [self.tasks[(index + j) % k] for j in range(k)]

    def episode_seeds(self, participant: ParticipantSpec) -> list[int]:
        """Task seeds of a participant's episodes (the key-log convention of study.session.dialogue)."""
        from study.session.dialogue import session_episode_seed

        return [session_episode_seed(participant.seed, e) for e in range(self.episodes_per_task)]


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
    c.no_unknown(raw, {"study", "robot", "participants", "participant_groups", "human_poses"}, "")
    st = c.get(raw, "study", "", dict)
    c.no_unknown(st, {"id", "description", "seed", "tasks", "methods", "episodes_per_task", "particles",
                      "counterbalance", "model_preset", "record"}, "study")
    study_id = c.get(st, "id", "study", str)
    if (problem := id_problem(study_id)) is not None:
        raise c.fail("study.id", problem.split("; ")[0], problem.split("; ")[1])
    tasks = tuple(c.get(st, "tasks", "study", list))
    for t in tasks:
        if t not in study_tasks():
            raise c.fail("study.tasks", f"unknown task {t!r}", f"use tasks from {list(study_tasks())}")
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
    record = c.get(st, "record", "study", str, required=False, default="full")
    if record not in RECORD_MODES:
        raise c.fail("study.record", f"unknown mode {record!r}", f"use one of {list(RECORD_MODES)}")
    robot = _robot(c, raw, methods)
    conditions = _conditions(c, raw, tasks, methods, robot)
    poses = _human_poses(c, raw, tasks)
    participants = _participants(c, raw, tasks, path.parent, groups="participant_groups" in raw)
    participants += _participant_groups(c, raw, seed, {p.id for p in participants})
    designed = conditions or poses or any(o.get("policy", "scripted") != "scripted" for o in robot.values())
    replayed = [p.id for p in participants if p.kind == "keylog"]
    if designed and replayed:
        raise c.fail("participants", f"key-log participants ({', '.join(replayed[:3])}) cannot take part in a study "
                     "with query policies, policy conditions or varied human poses (their logs answer the scripted "
                     "robot at the default poses)", "use scripted participants or remove those options")
    return Protocol(
        path=path, sha256=hashlib.sha256(data).hexdigest(), study=study_id,
        description=c.get(st, "description", "study", str, required=False, default=""),
        seed=seed, tasks=tasks, methods=methods, episodes_per_task=episodes, particles=particles,
        counterbalance=counterbalance, preset=preset, robot={t: robot.get(t, {}) for t in tasks},
        participants=participants, raw=raw, conditions=conditions, human_poses=poses, record=record,
    )


def _robot(c: _Checker, raw: dict, methods: tuple[str, ...] = METHODS) -> dict[str, dict[str, Any]]:
    """The robot policy options per task (see study.tasks.robot.make_policy), checked."""
    robot = c.get(raw, "robot", "", dict, required=False, default={})
    c.no_unknown(robot, {*study_tasks(), "conditions"}, "robot")
    out: dict[str, dict[str, Any]] = {}
    for task, opts in robot.items():
        if task == "conditions":
            continue
        where = f"robot.{task}"
        if not isinstance(opts, dict):
            raise c.fail(where, f"must be a table of policy options, got {type(opts).__name__} {opts!r}",
                         f"write it as [robot.{task}] with keys from {sorted(robot_options(task))}")
        allowed = robot_options(task)
        for key in opts:
            if key not in allowed:
                fix = f"use one of {sorted(allowed)}" if allowed else f"remove it ({task} has no policy options)"
                raise c.fail(f"{where}.{key}", "is not a known policy option", fix)
        _check_task_params(c, opts, where, (task,))
        _policy_options(c, opts, where, methods, single="conditions" not in robot)
        out[task] = dict(opts)
    return out


def _check_task_params(c: _Checker, opts: dict, where: str, tasks: tuple[str, ...]) -> None:
    """A task's own scripted-policy parameters in `opts`, checked by each task that takes them."""
    for task in tasks:
        cls = _task(task)
        for key in cls.policy_params:
            if key in opts:
                problem = cls.policy_param_problem(key, opts[key])
                if problem:
                    raise c.fail(f"{where}.{key}", *problem)


def _policy_options(c: _Checker, opts: dict, where: str, methods: tuple[str, ...], single: bool) -> None:
    """`policy`, `query_cost` and `belief` of one policy table. `single`: the table is the task's
    only policy, so an option of the other policy is an error (with [[robot.conditions]] the
    task table holds defaults for both kinds of condition)."""
    if "policy" in opts and opts["policy"] not in ROBOT_POLICIES:
        raise c.fail(f"{where}.policy", f"unknown policy {opts['policy']!r}", f"use one of {list(ROBOT_POLICIES)}")
    if "query_cost" in opts:
        v = opts["query_cost"]
        ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and 0 <= v <= MAX_QUERY_COST
        if not ok:
            raise c.fail(f"{where}.query_cost", f"must be a number of nats within [0, {MAX_QUERY_COST:g}], got {v!r}",
                         "give e.g. query_cost = 0.2")
    if "belief" in opts:
        b = opts["belief"]
        if b != "bayes" and b not in methods:
            raise c.fail(f"{where}.belief", f"must be \"bayes\" or a method of study.methods {list(methods)}, got {b!r}",
                         "name a method the study runs (the policy reads its live belief) or \"bayes\"")
    if single:
        policy = opts.get("policy", "scripted")
        for key, owner in policy_only(_all_policy_params()).items():
            if key in opts and owner != policy:
                raise c.fail(f"{where}.{key}", f"is only used by policy = \"{owner}\", this one is \"{policy}\"",
                             f"remove it or set policy = \"{owner}\"")


def _conditions(c: _Checker, raw: dict, tasks: tuple[str, ...], methods: tuple[str, ...],
                robot: dict[str, dict[str, Any]]) -> tuple[Condition, ...]:
    """[[robot.conditions]]: the levels of the within-subject robot-policy factor, each merged with
    the task tables' defaults (`order` for scripted, `query_cost` for information_gain)."""
    items = (raw.get("robot") or {}).get("conditions") if isinstance(raw.get("robot"), dict) else None
    if items is None:
        return ()
    if not isinstance(items, list) or len(items) < 2 or not all(isinstance(i, dict) for i in items):
        raise c.fail("robot.conditions", "must be at least two [[robot.conditions]] tables (a within-subject factor)",
                     "add one table per policy condition, each with `id` and `policy`")
    for task, opts in robot.items():
        for key in ("policy", "belief"):
            if key in opts:
                raise c.fail(f"robot.{task}.{key}", "cannot be set per task when [[robot.conditions]] are given",
                             "set it in each condition instead")
    out, seen = [], set()
    for i, item in enumerate(items):
        where = f"robot.conditions[{i}]"
        c.no_unknown(item, {"id", *GENERIC_POLICY_OPTIONS, *_all_policy_params()}, where)
        cid = _unique_id(c, item, where, seen, "condition")
        policy = c.get(item, "policy", where, str)
        _policy_options(c, item, where, methods, single=True)
        _check_task_params(c, item, where, study_tasks())
        options = {}
        for task in tasks:
            own = set(_task(task).policy_params)
            merged = {k: v for k, v in robot.get(task, {}).items() if policy_only(own).get(k) == policy}
            merged.update({k: v for k, v in item.items()
                           if k != "id" and (k in GENERIC_POLICY_OPTIONS or k in own)})
            options[task] = merged
        out.append(Condition(cid, options))
    return tuple(out)


def _human_poses(c: _Checker, raw: dict, tasks: tuple[str, ...]) -> dict[str, tuple[str, ...]]:
    """[human_poses]: per task, the human's named poses, cycled over a participant's episodes."""
    table = c.get(raw, "human_poses", "", dict, required=False, default={})
    out = {}
    for task, poses in table.items():
        where = f"human_poses.{task}"
        posed = sorted(t for t in study_tasks() if task_poses(t))
        if task not in posed:
            raise c.fail(where, "is not a task with named human poses", f"use one of {posed}")
        if task not in tasks:
            raise c.fail(where, f"is not a task of this study {list(tasks)}", "remove it or add the task to study.tasks")
        ok = isinstance(poses, list) and poses and all(isinstance(p, str) and p in task_poses(task) for p in poses)
        if not ok:
            raise c.fail(where, f"must be a non-empty list of poses from {list(task_poses(task))}, got {poses!r}",
                         f"use e.g. {task} = {list(task_poses(task))}")
        out[task] = tuple(poses)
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


def _participants(c: _Checker, raw: dict, tasks: tuple[str, ...], base: Path,
                  groups: bool = False) -> tuple[ParticipantSpec, ...]:
    items = c.get(raw, "participants", "", list, required=not groups, default=[])
    if not items and not groups:
        raise c.fail("participants", "is empty", "add at least one [[participants]] or [[participant_groups]] table")
    out, seen = [], set()
    for i, p in enumerate(items):
        where = f"participants[{i}]"
        if not isinstance(p, dict):
            raise c.fail(where, "must be a table", "write it as [[participants]]")
        c.no_unknown(p, set().union(*PARTICIPANT_KEYS.values()), where)
        pid = _unique_id(c, p, where, seen, "participant")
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


GROUP_KEYS = {"count", "kind", "id_prefix", "seed_base", "params", "distributions"}
DISTRIBUTIONS = ("uniform", "normal", "choice")
MAX_PARTICIPANTS = 100_000


def _participant_groups(c: _Checker, raw: dict, study_seed: int, taken: set[str]) -> tuple[ParticipantSpec, ...]:
    """Scripted participants generated by ``[[participant_groups]]``: ``count`` of them, ids
    ``<id_prefix><number>`` (zero-padded), seeds ``seed_base + number``, fixed ``params`` and
    parameters drawn per participant from ``distributions`` (``uniform = [low, high]``,
    ``normal = [mean, sd]`` clipped to the parameter's range, ``choice = [values]``), seeded by
    the study seed and the group's index so the same protocol always gives the same people."""

    groups = c.get(raw, "participant_groups", "", list, required=False, default=[])
    out: list[ParticipantSpec] = []
    for g, group in enumerate(groups):
        where = f"participant_groups[{g}]"
        if not isinstance(group, dict):
            raise c.fail(where, "must be a table", "write it as [[participant_groups]]")
        c.no_unknown(group, GROUP_KEYS, where)
        count = c.int_in(group, "count", where, 1, MAX_PARTICIPANTS)
        kind = c.get(group, "kind", where, str, required=False, default="scripted")
        if kind != "scripted":
            raise c.fail(f"{where}.kind", f"a group generates scripted participants, not {kind!r}",
                         'use kind = "scripted" (list key-log participants one by one in [[participants]])')
        prefix = c.get(group, "id_prefix", where, str)
        width = max(4, len(str(count)))
        if id_problem(f"{prefix}{'0' * width}") is not None:
            raise c.fail(f"{where}.id_prefix", f"{prefix!r} does not start a usable id",
                         f"ids are <id_prefix><number>: {ID_RULE}")
        base = c.int_in(group, "seed_base", where, 0, MAX_SEED - count)
        params = c.get(group, "params", where, dict, required=False, default={})
        c.no_unknown(params, SCRIPTED_KEYS - {"seed"}, f"{where}.params")
        fixed = {k: _number(c, f"{where}.params.{k}", v) for k, v in params.items()}
        dists = c.get(group, "distributions", where, dict, required=False, default={})
        c.no_unknown(dists, SCRIPTED_KEYS - {"seed"}, f"{where}.distributions")
        both = sorted(set(fixed) & set(dists))
        if both:
            raise c.fail(f"{where}.distributions.{both[0]}", "is also fixed in params",
                         "give each parameter either a fixed value or a distribution")
        draws = {k: _distribution(c, f"{where}.distributions.{k}", v) for k, v in sorted(dists.items())}
        rng = np.random.default_rng([study_seed, g])
        for i in range(1, count + 1):
            pid = f"{prefix}{i:0{width}d}"
            if pid in taken:
                raise c.fail(f"{where}.id_prefix", f"generates the id {pid!r}, which another participant has",
                             "give the group another id_prefix")
            taken.add(pid)
            values = dict(fixed)
            for k, (name, args) in draws.items():
                values[k] = _draw(rng, k, name, args)
            out.append(ParticipantSpec(pid, "scripted", base + i, params=values))
    return tuple(out)


def _distribution(c: _Checker, key: str, spec: Any) -> tuple[str, list[float]]:
    """One ``{uniform = [low, high]}``, ``{normal = [mean, sd]}`` or ``{choice = [v, ...]}``,
    every value a valid setting of the parameter (a normal's mean; its draws are clipped)."""
    if not isinstance(spec, dict) or len(spec) != 1 or next(iter(spec)) not in DISTRIBUTIONS:
        raise c.fail(key, f"must be one of {{uniform = [low, high]}}, {{normal = [mean, sd]}}, {{choice = [...]}}, "
                     f"got {spec!r}", "fix the distribution")
    name, args = next(iter(spec.items()))
    if not isinstance(args, list) or not args or (name != "choice" and len(args) != 2):
        raise c.fail(f"{key}.{name}", f"needs {'a non-empty list' if name == 'choice' else 'two numbers'}, got {args!r}",
                     "fix the list")
    if name == "normal":
        _number(c, key, args[0])
        sd = args[1]
        if not isinstance(sd, int | float) or isinstance(sd, bool) or not math.isfinite(sd) or sd < 0:
            raise c.fail(f"{key}.normal", f"the sd must be a finite number >= 0, got {sd!r}", "fix it")
        return name, [float(args[0]), float(sd)]
    values = [_number(c, key, v) for v in args]
    if name == "uniform" and values[0] > values[1]:
        raise c.fail(f"{key}.uniform", f"low {values[0]:g} is above high {values[1]:g}", "swap them")
    return name, values


def _draw(rng: Any, param: str, name: str, args: list[float]) -> float:
    """One draw, rounded to 6 decimals (the value is written to manifests)."""
    if name == "uniform":
        x = rng.uniform(args[0], args[1])
    elif name == "choice":
        x = args[int(rng.integers(len(args)))]
    else:
        low, high, low_open = PARAM_RANGES[param]
        x = min(max(rng.normal(args[0], args[1]), low), high)
        if low_open and x <= low:
            x = args[0]  # a clipped draw onto an open bound takes the mean
    return round(float(x), 6)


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


def _unique_id(c, table: dict, where: str, seen: set[str], what: str) -> str:
    """The `id` of `table`: a valid id (study.session.protocol.id_problem) not used before in `seen`."""
    value = c.get(table, "id", where, str)
    if (problem := id_problem(value)) is not None:
        raise c.fail(f"{where}.id", problem.split("; ")[0], problem.split("; ")[1])
    if value in seen:
        raise c.fail(f"{where}.id", f"duplicate {what} id {value!r}", f"give every {what} its own id")
    seen.add(value)
    return value
