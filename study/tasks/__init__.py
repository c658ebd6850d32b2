"""The simulated tasks, rendered by MuJoCo, and the registry that names them.

A task is one module (a :class:`Task` subclass) plus its line in :data:`REGISTRY`; everything
else asks the registry (names, display names, presets, model settings, seed keys), so adding a
task touches nothing outside its own module.
"""

from __future__ import annotations

import importlib

from leapt.config import ModelConfig
from leapt.methods import TRAINABLE
from leapt.presets import PRESETS, TrainPreset
from study.tasks.base import CAMERAS, Step, Task, Truth
from study.tasks.robot import RobotPolicy

#: The registry: task name -> "module:class", imported on first use (one line per task).
REGISTRY: dict[str, str] = {
    "fetch_tool": "study.tasks.fetch_tool:FetchTool",
    "table_assembly": "study.tasks.table_assembly:TableAssembly",
    "false_belief": "study.tasks.false_belief:FalseBelief",
}
TASK_NAMES = tuple(REGISTRY)  #: the project's own tasks (a test may register more: :func:`task_names`)


def task_names() -> tuple[str, ...]:
    """Every registered task, in registry order."""
    return tuple(REGISTRY)


def task_class(name: str) -> type[Task]:
    """The class of task `name`; a clear error for an unknown name."""
    if name not in REGISTRY:
        raise ValueError(f"unknown task {name!r}; expected one of {list(REGISTRY)}")
    module, _, cls = REGISTRY[name].partition(":")
    return getattr(importlib.import_module(module), cls)


def seed_key(name: str) -> int:
    """The key that seeds task `name` (its class's `seed_key`): the same wherever the task stands
    in the registry. A task without one, or one whose key another registered task has, is refused."""
    task_class(name)  # an unknown name: the error that lists the tasks
    keys = {n: getattr(task_class(n), "seed_key", None) for n in REGISTRY}
    key, taken = keys[name], sorted(k for n, k in keys.items() if isinstance(k, int) and n != name)
    if not isinstance(key, int) or isinstance(key, bool):
        raise ValueError(f"task {name!r} ({REGISTRY[name]}) declares no seed_key; add `seed_key = <int>` to its "
                         f"class, an int no other task has (taken: {taken})")
    clash = [n for n, k in keys.items() if k == key and n != name]
    if clash:
        raise ValueError(f"tasks {name!r} ({REGISTRY[name]}) and {clash[0]!r} ({REGISTRY[clash[0]]}) both declare "
                         f"seed_key = {key}; give one of them an int no other task has (taken: {taken})")
    return key


def study_task_names() -> tuple[str, ...]:
    """The tasks participants answer in study sessions (those with a session policy)."""
    return tuple(n for n in REGISTRY if task_class(n).study_task)


def make_task(name: str, size: int = 64, seg_size: int = 128) -> Task:
    """A fresh task instance (its own MuJoCo model and renderers)."""
    return task_class(name)(size=size, seg_size=seg_size)


def make_policy(task: Task | str, **params: object) -> RobotPolicy:
    """The scripted session policy for ``task`` (a Task or its name), with policy parameters
    (``policy = "scripted"`` may be given; information-gain policies: study.session.query_policy). Each
    task states its own (`Task.session_policy`)."""
    cls = task_class(task) if isinstance(task, str) else type(task)
    params = dict(params)
    policy = params.pop("policy", "scripted")
    if policy != "scripted":
        raise ValueError(f"policy {policy!r} reads a belief; build it with study.session.query_policy.session_policy")
    return cls.session_policy(**params)


def train_preset(task: str, name: str) -> TrainPreset:
    """The training preset ``name`` (pilot|paper) of ``task``."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; expected one of {', '.join(PRESETS)}")
    return task_class(task).presets[name]


def model_config(task: str) -> ModelConfig:
    """The model settings of ``task``'s world models."""
    return ModelConfig(**task_class(task).model_settings)


def train_seed(task: str, method: str) -> int:
    """The initialisation seed the presets train `method` (a registered method or d_chi) on `task`
    with (default 0); a task's `train_seeds` that names no such model is refused."""
    seeds = task_class(task).train_seeds
    unknown = sorted(set(seeds) - set(TRAINABLE))
    if unknown:
        raise ValueError(f"task {task!r}: train_seeds names {unknown}; expected some of {list(TRAINABLE)}")
    return seeds.get(method, 0)


__all__ = ["CAMERAS", "REGISTRY", "TASK_NAMES", "Step", "Task", "Truth", "make_policy", "make_task", "model_config",
           "seed_key", "study_task_names", "task_class", "task_names", "train_preset", "train_seed"]
