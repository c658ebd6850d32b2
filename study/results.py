"""The results layer: one tidy schema for every table the project writes, the measures by name,
and one crash-safe writer.

Every results table is tidy (one row per observation, one column per variable) and takes its
columns from :data:`COLUMNS`, in the order each kind of table lists them:

=============  ==========================================================================
table          columns
=============  ==========================================================================
session        study, participant, task, method, episode, step, measure, value, the step's
               dialogue (query, answer, honest_answer, response_time) and, with a query
               design, condition and human_pose (`session_fields`)
trials         one row per exchange (the robot asked, the participant answered): who, where,
               the query, answer and honest answer, whether they agree, the response time and
               whether it was practice (`TRIAL_FIELDS`); `sidecar` describes its columns
evaluation     task, condition, hidden, method, episode, step, measure, value (`EVALUATION_FIELDS`)
dialogue       what `leapt-study record` writes per answered step (`DIALOGUE_LOG_FIELDS`)
=============  ==========================================================================

The session's measures are declared once (:data:`SESSION_MEASURES`), each with the `Truth`
attribute it is scored against, so the runner, the recording and the report name them alike.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from study import outputs


@dataclass(frozen=True)
class Column:
    """One variable of the results tables: its name, type, meaning and unit (None: none)."""

    name: str
    dtype: type
    meaning: str
    unit: str | None = None


COLUMNS: dict[str, Column] = {c.name: c for c in (
    Column("study", str, "the protocol's study id"),
    Column("participant", str, "the participant's id"),
    Column("task", str, "the task (study.tasks registry name)"),
    Column("condition", str, "the robot-policy condition of a query design, or the evaluation's test condition"),
    Column("human_pose", str, "the human's named pose of a query design ('default' without one)"),
    Column("hidden", str, "the evaluation episode's hidden state (its cell of the task's balanced test block)"),
    Column("method", str, "the belief model (or 'robot' for the robot's behaviour, 'bayes_limit' for the exact sampler)"),
    Column("episode", int, "episode index within the participant's task (or the evaluation's episode)"),
    Column("step", int, "time step t of the episode (0: the reset step)"),
    Column("measure", str, "what `value` measures (SESSION_MEASURES, the evaluation's measures)"),
    Column("value", float, "the measure's value"),
    Column("query", str, "the robot's query that led to this step (empty: none asked)"),
    Column("answer", str, "the answer the participant gave"),
    Column("honest_answer", str, "the answer a Bayes-rational participant in that seat would give"),
    Column("response_time", float, "the participant's response time", "s"),
    Column("robot_action", str, "the robot's action in the step"),
    Column("agree", bool, "whether the answer equals the honest answer"),
    Column("practice", bool, "whether the exchange belongs to a practice episode (not analysed)"),
)}

SESSION_FIELDS = ("study", "participant", "task", "method", "episode", "step", "measure", "value")
#: the results columns of one exchange (empty where the robot asked nothing), so that the report
#: can relate a KL to a wrong or coarse answer
DIALOGUE_FIELDS = ("query", "answer", "honest_answer", "response_time")
DESIGN_FIELDS = ("condition", "human_pose")  # a protocol with a query design adds these
EVALUATION_FIELDS = ("task", "condition", "hidden", "method", "episode", "step", "measure", "value")
DIALOGUE_LOG_FIELDS = ("participant", "task", "episode", "step", "query", "answer", "response_time",
                       "honest_answer", "robot_action")
#: trials.csv: one row per exchange of a session (steps where the robot asked nothing have none)
TRIAL_FIELDS = ("study", "participant", "task", "condition", "human_pose", "episode", "step", "query",
                "answer", "honest_answer", "agree", "response_time", "practice")
assert all(f in COLUMNS for f in (*SESSION_FIELDS, *DIALOGUE_FIELDS, *DESIGN_FIELDS, *EVALUATION_FIELDS,
                                  *DIALOGUE_LOG_FIELDS, *TRIAL_FIELDS))


def session_fields(design: bool) -> tuple[str, ...]:
    """The columns of a session's results: the tidy core, the dialogue, and the design's columns
    when the protocol has a query design (older protocols keep their columns, byte for byte)."""
    return SESSION_FIELDS + DIALOGUE_FIELDS + (DESIGN_FIELDS if design else ())


_JSON_TYPES = {str: "string", int: "integer", float: "number", bool: "boolean"}


def sidecar(fields: Iterable[str], levels: dict[str, dict[str, str]]) -> dict[str, dict]:
    """The data dictionary of a table, as a BIDS tabular-file sidecar (Psych-DS keeps the same
    per-column fields): per column its Description, DataType, Units where it has one and Levels
    (value -> meaning) where `levels` lists them."""
    out = {}
    for f in fields:
        c = COLUMNS[f]
        entry = {"LongName": f.replace("_", " "), "Description": c.meaning, "DataType": _JSON_TYPES[c.dtype]}
        if c.unit:
            entry["Units"] = c.unit
        if f in levels:
            entry["Levels"] = dict(levels[f])
        out[f] = entry
    return out


def dtypes(fields: Iterable[str]) -> dict[str, type]:
    """The pandas dtypes of the text columns among `fields` (numbers are parsed and checked)."""
    return {f: str for f in fields if COLUMNS[f].dtype is str}


@dataclass(frozen=True)
class Measure:
    """A session measure: its name in the results, the `Truth` attribute it is scored against
    and which of a method's beliefs it scores."""

    name: str
    target: str  #: the attribute of study.tasks.Truth the samples are scored against
    belief: str  #: "robot_belief" (the robot's own) or "human_belief" (belief perspective-taking)
    kind: str  #: "kl" (KL of the sample histogram from the target) or "share" (samples consistent)


#: The human-study measures (paper §V): both beliefs against the Bayes posterior of what the
#: participant communicated, which in the study's seats is the robot's exact belief.
SESSION_MEASURES: tuple[Measure, ...] = (
    Measure("robot_belief_kl", "robot_belief", "robot_belief", "kl"),
    Measure("human_belief_kl", "robot_belief", "human_belief", "kl"),
    Measure("human_belief_consistent", "robot_belief", "human_belief", "share"),
)
MEASURE_NAMES = tuple(m.name for m in SESSION_MEASURES)
DV = "human_belief_kl"  #: the dependent variable of the human study


def format_value(v: float) -> str:
    """A number as the results tables write it (10 decimals, shortest repr)."""
    return repr(round(float(v), 10))


def to_csv(rows: Iterable[dict], fields: tuple[str, ...], header: bool = True) -> str:
    """Rows as CSV text in `fields` order (None and missing cells empty)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n", extrasaction="ignore")
    if header:
        w.writeheader()
    w.writerows({k: ("" if r.get(k) is None else r[k]) for k in fields} for r in rows)
    return buf.getvalue()


class TidyTable:
    """A results table on disk written in groups (an episode, a participant, a task), crash-safe:
    every :meth:`add` rewrites the whole file atomically, so a kill leaves the table as it was after
    the last finished group, never half a group. Rows already on disk are read back as text and
    kept; :meth:`add` of a group that is already there checks that it reproduces exactly."""

    def __init__(self, path: str | os.PathLike[str], fields: tuple[str, ...], key: tuple[str, ...]) -> None:
        self.path, self.fields, self.key = Path(path), tuple(fields), tuple(key)
        self.groups: dict[tuple[str, ...], list[dict[str, str]]] = {}
        if self.path.exists():
            with open(self.path, encoding="utf-8", newline="") as f:
                for row in csv.DictReader(f):
                    self.groups.setdefault(tuple(row[k] for k in self.key), []).append(row)

    def as_text(self, rows: Iterable[dict]) -> list[dict[str, str]]:
        return [{f: "" if r.get(f) is None else str(r[f]) for f in self.fields} for r in rows]

    def add(self, group: tuple, rows: Iterable[dict]) -> bool:
        """Write `rows` as `group`; returns False (and writes nothing) when the group is already
        there with exactly these rows, and raises ValueError when it is there with other rows."""
        key, text = tuple(str(g) for g in group), self.as_text(rows)
        if key in self.groups:
            if self.groups[key] != text:
                raise ValueError(f"{self.path}: group {key} no longer reproduces the rows written before")
            return False
        self.groups[key] = text
        outputs.atomic_write(self.path, to_csv([r for rs in self.groups.values() for r in rs], self.fields))
        return True


def write_table(path: str | os.PathLike[str], rows: Iterable[dict], fields: tuple[str, ...]) -> Path:
    """A whole results table, written atomically."""
    outputs.atomic_write(Path(path), to_csv(rows, fields))
    return Path(path)


def append_rows(path: str | os.PathLike[str], rows: Iterable[dict], fields: tuple[str, ...]) -> None:
    """Append rows to a CSV that a live process extends step by step (a keyboard session's log):
    the header when the file is new; flushed and fsynced, so a crash loses no answered step."""
    path = Path(path)
    new = not path.exists() or path.stat().st_size == 0
    with open(path, "a", newline="", encoding="utf-8") as f:
        f.write(to_csv(rows, fields, header=new))
        f.flush()
        os.fsync(f.fileno())
