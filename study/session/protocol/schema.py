"""The schema check of a protocol file: its path, its TOML and every table whose keys the protocol
itself defines ([study], [[participants]], [[participant_groups]]), before any heavy import.

`leapt-study run` calls :func:`check_schema` first, so a missing file, a syntax error or a bad
value is refused in a fraction of a second, not after torch, SciPy and Rerun are imported. It
imports nothing heavy at module level (`python -X importtime -c "import
study.session.protocol.schema"`): the standard library, the model presets and the task names
(`study.registry`, read without importing MuJoCo). The tables whose keys the tasks declare
([robot.<task>], [[robot.conditions]], [human_poses]) are checked next, with the task classes, by
`study.session.protocol.load.load_protocol`, which starts with this check.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

from leapt.config import METHODS
from leapt.presets import PRESETS
from study.errors import UserError
from study.registry import study_task_names
from study.session.protocol.checks import MAX_SEED, Checker, id_problem
from study.session.protocol.participant_table import ParticipantSpec, participant_groups
from study.session.protocol.participant_table import participants as participant_tables

MAX_EPISODES = 1000
MAX_PARTICLES = 1024
#: What a session records per participant: everything; the dialogue, beliefs and KL without the
#: image streams; or no .rrd at all (results.csv only), for large simulated studies (docs/SCALE.md).
RECORD_MODES = ("full", "beliefs", "none")
TOP_LEVEL_KEYS = {"study", "robot", "participants", "participant_groups", "human_poses"}
STUDY_KEYS = {"id", "description", "seed", "tasks", "methods", "episodes_per_task", "particles",
              "counterbalance", "model_preset", "record"}


@dataclass(frozen=True)
class StudyTable:
    """The [study] table, checked (the first fields of :class:`study.session.protocol.load.Protocol`)."""

    study: str  # its id
    description: str
    seed: int
    tasks: tuple[str, ...]
    methods: tuple[str, ...]
    episodes_per_task: int
    particles: int
    counterbalance: str
    preset: str
    record: str


@dataclass(frozen=True)
class Schema:
    """A protocol file that passed the schema check: its bytes, its TOML, the [study] table and
    the participants (the robot and pose tables are still to be checked)."""

    path: Path
    data: bytes
    raw: dict
    study: StudyTable
    participants: tuple[ParticipantSpec, ...]


def read_toml(path: Path) -> tuple[bytes, dict]:
    """The file's bytes and its TOML, or a UserError naming the path or the syntax error."""
    try:
        data = path.read_bytes()
    except OSError as err:
        raise UserError(f"{path}: cannot read the protocol ({err.strerror}); check the path") from None
    try:
        return data, tomllib.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
        raise UserError(f"{path}: not valid TOML ({err}); fix the syntax") from None


def _tasks_and_methods(c: Checker, st: dict) -> tuple[tuple[str, ...], tuple[str, ...]]:
    tasks = tuple(c.get(st, "tasks", "study", list))
    for t in tasks:
        if t not in study_task_names():
            raise c.fail("study.tasks", f"unknown task {t!r}", f"use tasks from {list(study_task_names())}")
    if not tasks or len(set(tasks)) != len(tasks):
        raise c.fail("study.tasks", "must list at least one task, each once", "fix the list")
    methods = tuple(c.get(st, "methods", "study", list, required=False, default=list(METHODS)))
    for m in methods:
        if m not in METHODS:
            raise c.fail("study.methods", f"unknown method {m!r}", f"use methods from {list(METHODS)}")
    if len(methods) < 2 or len(set(methods)) != len(methods):
        raise c.fail("study.methods", "needs at least two distinct methods to compare", "fix the list")
    return tasks, methods


def _sizes(c: Checker, st: dict) -> tuple[int, int]:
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
    return episodes, particles


def study_table(c: Checker, st: dict) -> StudyTable:
    """The [study] table, checked: id, tasks, methods, episodes, particles, counterbalance,
    preset, seed and record mode."""
    c.no_unknown(st, STUDY_KEYS, "study")
    study_id = c.get(st, "id", "study", str)
    if (problem := id_problem(study_id)) is not None:
        raise c.fail("study.id", problem.split("; ")[0], problem.split("; ")[1])
    tasks, methods = _tasks_and_methods(c, st)
    episodes, particles = _sizes(c, st)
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
    description = c.get(st, "description", "study", str, required=False, default="")
    return StudyTable(study_id, description, seed, tasks, methods, episodes, particles, counterbalance,
                      preset, record)


def check_schema(path: str | Path) -> Schema:
    """Read the protocol and check its path, its TOML, its top-level keys, the [study] table and
    the participants (key-log files must exist); a UserError names the file, the key and the fix."""
    path = Path(path)
    data, raw = read_toml(path)
    c = Checker(path)
    c.no_unknown(raw, TOP_LEVEL_KEYS, "")
    st = study_table(c, c.get(raw, "study", "", dict))
    people = participant_tables(c, raw, st.tasks, path.parent, groups="participant_groups" in raw)
    people += participant_groups(c, raw, st.seed, {p.id for p in people})
    return Schema(path, data, raw, st, people)
