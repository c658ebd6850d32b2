"""The layering rules of docs/ARCHITECTURE.md, read from the source: who may import what, no import
cycle, no lazy import of the project's own modules outside `study/commands/`, small modules and
functions."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("leapt", "participants", "study")
MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 60


def modules() -> dict[str, Path]:
    """Dotted module name -> file, for every module of the three packages."""
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


MODULES = modules()


def imports(path: Path, top_level: bool | None = None) -> list[tuple[str, int]]:
    """(imported module, line) of every import in `path`; `top_level` True: only module-level
    ones, False: only those inside functions, None: all."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    nested = {id(n) for f in ast.walk(tree) if isinstance(f, ast.FunctionDef | ast.AsyncFunctionDef)
              for n in ast.walk(f) if isinstance(n, ast.Import | ast.ImportFrom)}
    found = []
    for n in ast.walk(tree):
        if not isinstance(n, ast.Import | ast.ImportFrom) or (top_level is not None and (id(n) in nested) == top_level):
            continue
        if isinstance(n, ast.Import):
            found += [(a.name, n.lineno) for a in n.names]
        elif n.level == 0 and n.module:
            # `from pkg import sub` imports the module pkg.sub when there is one
            found += [(f"{n.module}.{a.name}" if f"{n.module}.{a.name}" in MODULES else n.module, n.lineno)
                      for a in n.names]
    return found


def offenders(package: str, banned: tuple[str, ...]) -> list[str]:
    return [f"{p.relative_to(ROOT)}:{line} imports {name}" for m, p in MODULES.items() if m.split(".")[0] == package
            for name, line in imports(p) if name.split(".")[0] in banned]


def test_the_model_library_knows_no_simulator_viewer_or_study():
    assert offenders("leapt", ("mujoco", "rerun", "study", "participants")) == []


def test_participants_import_nothing_from_the_study():
    assert offenders("participants", ("study", "mujoco", "rerun", "torch")) == []


def test_only_the_recording_package_imports_rerun():
    found = [f"{p.relative_to(ROOT)}:{line}" for m, p in MODULES.items() if not m.startswith("study.recording")
             for name, line in imports(p) if name.split(".")[0] == "rerun"]
    assert found == []


def test_no_import_cycle():
    graph = {m: {name for name, _ in imports(p, top_level=True) if name in MODULES and name != m}
             for m, p in MODULES.items()}
    state: dict[str, int] = {}  # 1: on the current path, 2: done

    def visit(m: str, path: list[str]) -> list[str] | None:
        state[m] = 1
        for dep in sorted(graph[m]):
            if state.get(dep) == 1:
                return [*path[path.index(dep):], dep] if dep in path else [*path, m, dep]
            if dep not in state and (cycle := visit(dep, [*path, dep])):
                return cycle
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state:
            assert (cycle := visit(m, [m])) is None, " -> ".join(cycle)


def test_the_project_is_imported_lazily_only_by_the_commands():
    """Heavy or optional third-party libraries (matplotlib, Ray, safetensors, ...) may be imported
    where they are used; the project's own modules only at the top, so the dependency graph is
    the one the imports show."""
    found = [f"{p.relative_to(ROOT)}:{line} imports {name}" for m, p in MODULES.items()
             if not m.startswith("study.commands")
             for name, line in imports(p, top_level=False) if name.split(".")[0] in PACKAGES]
    assert found == []


@pytest.mark.parametrize("module", sorted(MODULES))
def test_modules_and_functions_are_small(module):
    path = MODULES[module]
    text = path.read_text(encoding="utf-8")
    assert text.count("\n") <= MAX_MODULE_LINES, f"{path.relative_to(ROOT)} has {text.count(chr(10))} lines"
    for f in ast.walk(ast.parse(text)):
        if isinstance(f, ast.FunctionDef | ast.AsyncFunctionDef):
            assert f.end_lineno - f.lineno + 1 <= MAX_FUNCTION_LINES, f"{path.relative_to(ROOT)}:{f.lineno} {f.name}"
