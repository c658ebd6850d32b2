"""The three simulated tasks of the paper, rendered by MuJoCo."""

from __future__ import annotations

import importlib

from study.tasks.base import CAMERAS, Step, Task, Truth

#: The registry: task name -> "module:class", imported on first use (one line per task).
REGISTRY: dict[str, str] = {
    "fetch_tool": "study.tasks.fetch_tool:FetchTool",
    "table_assembly": "study.tasks.table_assembly:TableAssembly",
    "false_belief": "study.tasks.false_belief:FalseBelief",
}
TASK_NAMES = tuple(REGISTRY)


def task_class(name: str) -> type[Task]:
    """The class of task `name`; a clear error for an unknown name."""
    if name not in REGISTRY:
        raise ValueError(f"unknown task {name!r}; expected one of {list(TASK_NAMES)}")
    module, _, cls = REGISTRY[name].partition(":")
    return getattr(importlib.import_module(module), cls)


def make_task(name: str, size: int = 64, seg_size: int = 128) -> Task:
    """A fresh task instance (its own MuJoCo model and renderers)."""
    return task_class(name)(size=size, seg_size=seg_size)


__all__ = ["CAMERAS", "REGISTRY", "TASK_NAMES", "Step", "Task", "Truth", "make_task", "task_class"]
