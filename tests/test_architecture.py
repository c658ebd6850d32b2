"""The layering rules of docs/ARCHITECTURE.md, read from the source: who may import what (between
modules and between packages: the "may import" table), no import cycle, no loop between packages,
no lazy import of the project's own modules outside `study/commands/`, small modules and
functions."""

from __future__ import annotations

import ast
import re
from collections.abc import Iterable, Mapping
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


def _type_checking(test: ast.expr) -> bool:
    """`if TYPE_CHECKING:` or `if typing.TYPE_CHECKING:`."""
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def imports(path: Path, top_level: bool | None = None, runtime: bool = False) -> list[tuple[str, int]]:
    """(imported module, line) of every import in `path`; `top_level` True: only module-level
    ones, False: only those inside functions, None: all; `runtime`: without those under
    `if TYPE_CHECKING:` (annotations only: they obey the layering but make no import cycle)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    nested = {id(n) for f in ast.walk(tree) if isinstance(f, ast.FunctionDef | ast.AsyncFunctionDef)
              for n in ast.walk(f) if isinstance(n, ast.Import | ast.ImportFrom)}
    typing_only = {id(n) for i in ast.walk(tree) if isinstance(i, ast.If) and _type_checking(i.test)
                   for b in i.body for n in ast.walk(b)} if runtime else set()
    found = []
    for n in ast.walk(tree):
        if not isinstance(n, ast.Import | ast.ImportFrom) or (top_level is not None and (id(n) in nested) == top_level):
            continue
        if id(n) in typing_only:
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


def find_cycle(graph: Mapping[str, Iterable[str]]) -> list[str] | None:
    """One cycle of a directed graph as its nodes, the first again at the end (None: there is none)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done

    def visit(m: str, path: list[str]) -> list[str] | None:
        state[m] = 1
        for dep in sorted(graph.get(m, ())):
            if state.get(dep) == 1:
                return [*path[path.index(dep):], dep]
            if dep not in state and (cycle := visit(dep, [*path, dep])):
                return cycle
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (cycle := visit(m, [m])):
            return cycle
    return None


def test_no_import_cycle():
    graph = {m: {name for name, _ in imports(p, top_level=True, runtime=True) if name in MODULES and name != m}
             for m, p in MODULES.items()}
    assert (cycle := find_cycle(graph)) is None, " -> ".join(cycle)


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


# ---- packages: the "may import" table of docs/ARCHITECTURE.md ------------------------------------
#: The shared layer: the modules directly in study/, each a unit of its own (study/cli.py is the
#: commands' entry point and belongs to study/commands/).
SHARED = ("study", "study.errors", "study.outputs", "study.results", "study.manifest", "study.registry",
          "study.names", "study.collect", "study.preview")
BASE = {"study.errors", "study.outputs"}  # what every study package may use: user errors, atomic writes

#: unit -> the units it may import (docs/ARCHITECTURE.md, "Packages and the direction of imports").
#: A unit is a package of study/ (study/tasks/, study/session/, ...), a module of the shared layer,
#: or one of the two libraries. The table has no loop, so a graph that obeys it has none either.
MAY_IMPORT: dict[str, set[str]] = {
    "leapt": set(),
    "participants": set(),
    "study": set(),
    "study.errors": set(),
    "study.outputs": {"study.errors"},
    "study.results": {"study.outputs", "study.errors"},
    "study.manifest": {"study.outputs", "study.errors"},
    "study.registry": {"study.errors", "leapt"},
    "study.tasks": {"leapt", "participants"},
    "study.names": {"study.tasks", "leapt"},
    "study.collect": {"study.tasks", "leapt"},
    "study.preview": {"study.tasks", "leapt"},
    "study.instrument": {"study.tasks", "leapt", *BASE},
    "study.trained": {"study.instrument", "study.tasks", "study.collect", "leapt", *BASE},
    "study.evaluation": {"study.trained", "study.instrument", "study.tasks", "study.names", "study.results",
                         "leapt", *BASE},
    "study.recording": {"study.tasks", "study.names", "study.results", "study.manifest", *BASE},
    "study.analysis": {"study.results", "study.manifest", "study.names", *BASE},
    "study.pages": {"study.analysis", "study.evaluation", "study.manifest", "study.names", "study.results",
                    "leapt", *BASE},
    "study.web": {"study.tasks", "participants", *BASE},
    "study.session": {"study.analysis", "study.evaluation", "study.recording", "study.trained",
                      "study.instrument", "study.web", "study.tasks", *SHARED, "leapt", "participants"},
}
MAY_IMPORT["study.commands"] = set(MAY_IMPORT)  # the commands may import everything (lazily)


def unit(module: str) -> str:
    """The unit of the package graph a module belongs to."""
    parts = module.split(".")
    if parts[0] != "study" or len(parts) == 1:
        return parts[0]
    if parts[1] == "cli":
        return "study.commands"
    return f"study.{parts[1]}"


def package_graph() -> dict[str, dict[str, list[str]]]:
    """unit -> imported unit -> the imports that draw the edge ("file:line imports module"): every
    import of the project's modules, those inside functions too. An import under `if TYPE_CHECKING:`
    draws none: it names a type for an annotation (where the real import would make a loop) and
    loads nothing."""
    graph: dict[str, dict[str, list[str]]] = {unit(m): {} for m in MODULES}
    for m, path in MODULES.items():
        for name, line in imports(path, runtime=True):
            if name in MODULES and unit(name) != unit(m):
                graph[unit(m)].setdefault(unit(name), []).append(f"{path.relative_to(ROOT)}:{line} imports {name}")
    return graph


def package_problems(graph: Mapping[str, Mapping[str, list[str]]], may_import: Mapping[str, set[str]]) -> list[str]:
    """What breaks the layering in `graph` (as `package_graph` draws it): a unit the table has no row
    for, every edge the table does not allow, and a loop between units, each with the imports
    that make it."""
    problems = [f"{u}: not in the table (add its row to MAY_IMPORT and docs/ARCHITECTURE.md)"
                for u in sorted(graph) if u not in may_import]
    problems += [f"{u} may not import {v}: {'; '.join(graph[u][v])}" for u in sorted(graph) if u in may_import
                 for v in sorted(graph[u]) if v not in may_import[u]]
    cycle = find_cycle({u: set(deps) for u, deps in graph.items()})
    if cycle:
        edges = [f"{a} -> {b} ({graph[a][b][0]})" for a, b in zip(cycle, cycle[1:], strict=False)]
        problems.append("loop between packages: " + ", ".join(edges))
    return problems


GRAPH = package_graph()


def test_the_packages_import_only_what_the_table_allows_and_make_no_loop():
    assert package_problems(GRAPH, MAY_IMPORT) == []


def test_the_table_itself_has_no_loop():
    assert find_cycle(MAY_IMPORT) is None


@pytest.mark.parametrize(("planted", "back_to"), [
    ("study/trained/store.py:1 imports study.evaluation.run", "study.evaluation"),  # trained -> evaluation
    ("study/instrument/classifiers.py:1 imports study.trained.store", "study.trained"),  # instrument -> trained
])
def test_a_planted_package_loop_is_caught_naming_its_modules(planted, back_to):
    importer = unit(planted.split(".py")[0].replace("/", "."))
    graph = {u: {v: list(w) for v, w in deps.items()} for u, deps in GRAPH.items()}
    graph[importer].setdefault(back_to, []).insert(0, planted)
    problems = package_problems(graph, MAY_IMPORT)
    assert f"{importer} may not import {back_to}: {planted}" in problems
    loop = next(p for p in problems if p.startswith("loop between packages: "))
    # the loop names the planted import and the real one back (e.g. evaluation/run.py -> trained.store)
    assert planted in loop and f"{back_to} -> {importer} (" in loop, loop
    real = GRAPH[back_to][importer][0]
    assert real in loop and re.match(rf"study/{back_to.split('.')[1]}/\w+\.py:\d+ imports {importer}\.", real)


def test_the_instrument_knows_nothing_of_the_evaluation_or_the_trained_models():
    """The classifiers measure every model: they sit below study/evaluation/ and study/trained/."""
    assert {v: w for v, w in GRAPH["study.instrument"].items() if v in ("study.evaluation", "study.trained")} == {}


def test_every_unit_has_its_row_in_the_architecture_document():
    text = (ROOT / "docs" / "ARCHITECTURE.md").read_text(encoding="utf-8")
    rows = {m.group(1) for m in re.finditer(r"^\| `([^`]+)`", text, re.M)}
    paths = {u: u if u in ("leapt", "participants") else u.replace(".", "/") for u in MAY_IMPORT}
    missing = [u for u, path in paths.items() if u != "study" and not ({f"{path}/", f"{path}.py"} & rows)]
    assert missing == [], f"docs/ARCHITECTURE.md's table has no row for {missing}"
