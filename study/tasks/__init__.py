"""The three simulated tasks of the paper, rendered by MuJoCo."""

from __future__ import annotations

from study.tasks.base import CAMERAS, Step, Task, Truth

TASK_NAMES = ("fetch_tool", "table_assembly", "false_belief")


def task_class(name: str) -> type[Task]:
    """The class of task `name`; a clear error for an unknown name."""
    if name == "fetch_tool":
        from study.tasks.fetch_tool import FetchTool as cls
    elif name == "table_assembly":
        from study.tasks.table_assembly import TableAssembly as cls
    elif name == "false_belief":
        from study.tasks.false_belief import FalseBelief as cls
    else:
        raise ValueError(f"unknown task {name!r}; expected one of {list(TASK_NAMES)}")
    return cls


def make_task(name: str, size: int = 64, seg_size: int = 128) -> Task:
    """A fresh task instance (its own MuJoCo model and renderers)."""
    return task_class(name)(size=size, seg_size=seg_size)


__all__ = ["CAMERAS", "TASK_NAMES", "Step", "Task", "Truth", "make_task", "task_class"]
