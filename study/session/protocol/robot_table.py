"""The robot tables of a protocol: each study task's policy options ([robot.<task>]), the policy
conditions of a query design ([[robot.conditions]]) and the human's named poses ([human_poses]).
What a task accepts is declared by the task (`study.tasks`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from study import names
from study.session.protocol.checks import Checker, unique_id
from study.session.query_policy import POLICIES
from study.tasks import study_task_names, task_class

METHODS = names.METHODS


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

#: Options of every study task's [robot.<task>] table; a task adds its scripted policy's own
#: parameters (`Task.policy_params`, checked by `Task.policy_param_problem`).
GENERIC_POLICY_OPTIONS = ("policy", "query_cost", "belief")
INFORMATION_GAIN_ONLY = {"query_cost": "information_gain", "belief": "information_gain"}
MAX_QUERY_COST = 100.0  # nats


def robot_options(task: str) -> set[str]:
    """The keys a [robot.<task>] table may hold."""
    return {*GENERIC_POLICY_OPTIONS, *task_class(task).policy_params}


def policy_only(task_params: set[str]) -> dict[str, str]:
    """Which policy each option belongs to: a task's own parameters to the scripted one."""
    return {**{k: "scripted" for k in task_params}, **INFORMATION_GAIN_ONLY}


def _all_policy_params() -> set[str]:
    return {k for t in study_task_names() for k in task_class(t).policy_params}


def task_poses(task: str) -> tuple[str, ...]:
    """The named human poses of a study task (`Task.human_poses`)."""
    return tuple(task_class(task).human_poses)


def robot_tables(c: Checker, raw: dict, methods: tuple[str, ...] = METHODS) -> dict[str, dict[str, Any]]:
    """The robot policy options per task (see study.tasks.make_policy), checked."""
    robot = c.get(raw, "robot", "", dict, required=False, default={})
    c.no_unknown(robot, {*study_task_names(), "conditions"}, "robot")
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


def _check_task_params(c: Checker, opts: dict, where: str, tasks: tuple[str, ...]) -> None:
    """A task's own scripted-policy parameters in `opts`, checked by each task that takes them."""
    for task in tasks:
        cls = task_class(task)
        for key in cls.policy_params:
            if key in opts:
                problem = cls.policy_param_problem(key, opts[key])
                if problem:
                    raise c.fail(f"{where}.{key}", *problem)


def _policy_options(c: Checker, opts: dict, where: str, methods: tuple[str, ...], single: bool) -> None:
    """`policy`, `query_cost` and `belief` of one policy table. `single`: the table is the task's
    only policy, so an option of the other policy is an error (with [[robot.conditions]] the
    task table holds defaults for both kinds of condition)."""
    if "policy" in opts and opts["policy"] not in POLICIES:
        raise c.fail(f"{where}.policy", f"unknown policy {opts['policy']!r}", f"use one of {list(POLICIES)}")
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


def conditions(c: Checker, raw: dict, tasks: tuple[str, ...], methods: tuple[str, ...],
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
        cid = unique_id(c, item, where, seen, "condition")
        policy = c.get(item, "policy", where, str)
        _policy_options(c, item, where, methods, single=True)
        _check_task_params(c, item, where, study_task_names())
        options = {}
        for task in tasks:
            own = set(task_class(task).policy_params)
            merged = {k: v for k, v in robot.get(task, {}).items() if policy_only(own).get(k) == policy}
            merged.update({k: v for k, v in item.items()
                           if k != "id" and (k in GENERIC_POLICY_OPTIONS or k in own)})
            options[task] = merged
        out.append(Condition(cid, options))
    return tuple(out)


def human_poses(c: Checker, raw: dict, tasks: tuple[str, ...]) -> dict[str, tuple[str, ...]]:
    """[human_poses]: per task, the human's named poses, cycled over a participant's episodes."""
    table = c.get(raw, "human_poses", "", dict, required=False, default={})
    out = {}
    for task, poses in table.items():
        where = f"human_poses.{task}"
        posed = sorted(t for t in study_task_names() if task_poses(t))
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
