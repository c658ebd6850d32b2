"""The registered tasks' names, known without importing the tasks.

`study.tasks.REGISTRY` names every task ("name": "module:Class"), but importing `study.tasks` loads
MuJoCo and the task base classes (a second or more at every start-up). The CLI's parsers (choices
such as `--task`) and the protocol's schema check (`study.session.protocol.schema`) need only the
names, so they read them here: from the registry's source and, for whether a task is a study task,
the `study_task = True` line of its class. Once `study.tasks` is imported (a test may register more
tasks at run time) the live registry answers instead. `tests/test_cli_startup.py` holds the two in
agreement.

The parsers read the names when they parse, not when a module is imported: :data:`TASKS` and
:data:`TASKS_OR_ALL` are live views (argparse `choices`, `--help` and shell completion iterate them),
so a command takes a task registered after its module was imported.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

from leapt.methods import Names
from study.errors import UserError

TASKS_DIR = Path(__file__).resolve().parent / "tasks"


def _module_tree(path: Path) -> ast.Module | None:
    try:
        return ast.parse(path.read_text(encoding="utf-8"))
    except (OSError, SyntaxError, UnicodeDecodeError):
        return None


def _assigned_name(node: ast.stmt) -> str | None:
    """The name a statement `name = ...` or `name: T = ...` assigns (None for any other statement)."""
    target = node.target if isinstance(node, ast.AnnAssign) else (
        node.targets[0] if isinstance(node, ast.Assign) and len(node.targets) == 1 else None)
    return target.id if isinstance(target, ast.Name) else None


def _registry_in_source() -> dict[str, str]:
    """The `REGISTRY = {...}` literal of study/tasks/__init__.py."""
    tree = _module_tree(TASKS_DIR / "__init__.py")
    for node in tree.body if tree else ():
        if _assigned_name(node) == "REGISTRY" and node.value is not None:
            return dict(ast.literal_eval(node.value))
    raise RuntimeError(f"{TASKS_DIR / '__init__.py'}: no `REGISTRY = {{...}}` literal to read the task names from")


#: The project's own tasks ("name": "module:Class"), as study/tasks/__init__.py lists them.
REGISTRY: dict[str, str] = _registry_in_source()
TASK_NAMES: tuple[str, ...] = tuple(REGISTRY)


def _live():
    """`study.tasks` when this process has imported it (then its registry is the truth)."""
    module = sys.modules.get("study.tasks")
    return module if module is not None and hasattr(module, "study_task_names") else None


def task_names() -> tuple[str, ...]:
    """Every registered task, in registry order (with those a test registered at run time)."""
    live = _live()
    return live.task_names() if live else TASK_NAMES


#: every registered task, read at each use (a parser's `choices`: checked and listed at parse time)
TASKS = Names(task_names)
#: the same and "all" (the choices of a `--task` that takes every task at once)
TASKS_OR_ALL = Names(lambda: (*task_names(), "all"))


def task_choice(value: str, option: str = "--task") -> tuple[str, ...]:
    """The tasks `--task value` names (every registered task for "all"); an unknown one is a
    `study.errors.UserError` that lists the tasks. For commands whose refusal is their own sentence
    (exit code 2 from `main`) rather than argparse's."""
    if value == "all":
        return task_names()
    if value not in task_names():
        raise UserError(f"{option} {value!r} is not a task; use one of {', '.join(task_names())} or all")
    return (value,)


def declares_study_task(entry: str) -> bool | None:
    """Whether the class of a registry entry ("module:Class") sets `study_task`: its own
    `study_task = True/False` line, False for a direct `Task` subclass without one (the base's
    default), None where its source cannot tell (another base class, a module outside study/tasks/)."""
    module, _, name = entry.partition(":")
    if not module.startswith("study.tasks."):
        return None
    tree = _module_tree(TASKS_DIR.joinpath(*module.split(".")[2:]).with_suffix(".py"))
    cls = next((n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == name), None) if tree else None
    if cls is None:
        return None
    for node in cls.body:
        if _assigned_name(node) == "study_task" and isinstance(node.value, ast.Constant):
            return bool(node.value.value)
    bases = [b.id for b in cls.bases if isinstance(b, ast.Name)]
    return False if bases == ["Task"] and len(cls.bases) == 1 else None


def study_task_names() -> tuple[str, ...]:
    """The tasks a protocol may study. Read from the source, a task whose class does not say is
    kept (the full check, `study.session.protocol.load`, decides it with the class itself)."""
    live = _live()
    if live:
        return live.study_task_names()
    return tuple(n for n, entry in REGISTRY.items() if declares_study_task(entry) is not False)
