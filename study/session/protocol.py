"""Study protocols: a TOML file naming the study's tasks, methods, participants and seeds.

Everything is validated before any work starts; every error names the file, the key and the fix
and reaches the user as a :class:`study.errors.UserError` (exit code 2).
"""

from __future__ import annotations

import hashlib
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from leapt.presets import PRESETS
from study import names
from study.errors import UserError
from study.session.dialogue import session_episode_seed
from study.session.protocol_checks import MAX_SEED, Checker, id_problem
from study.session.protocol_people import ParticipantSpec, participant_groups
from study.session.protocol_people import participants as participant_tables
from study.session.protocol_robot import Condition, human_poses, robot_tables
from study.session.protocol_robot import conditions as design_conditions
from study.tasks import study_task_names

METHODS = names.METHODS

MAX_EPISODES = 1000
MAX_PARTICLES = 1024
#: What a session records per participant: everything; the dialogue, beliefs and KL without the
#: image streams; or no .rrd at all (results.csv only), for large simulated studies (docs/SCALE.md).
RECORD_MODES = ("full", "beliefs", "none")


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
        return [session_episode_seed(participant.seed, e) for e in range(self.episodes_per_task)]


def _study_table(c: Checker, st: dict) -> tuple:
    """The [study] table, checked: id, tasks, methods, episodes, particles, counterbalance,
    preset, seed and record mode."""
    c.no_unknown(st, {"id", "description", "seed", "tasks", "methods", "episodes_per_task", "particles",
                      "counterbalance", "model_preset", "record"}, "study")
    study_id = c.get(st, "id", "study", str)
    if (problem := id_problem(study_id)) is not None:
        raise c.fail("study.id", problem.split("; ")[0], problem.split("; ")[1])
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
    return study_id, tasks, methods, episodes, particles, counterbalance, preset, seed, record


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
    c = Checker(path)
    c.no_unknown(raw, {"study", "robot", "participants", "participant_groups", "human_poses"}, "")
    st = c.get(raw, "study", "", dict)
    study_id, tasks, methods, episodes, particles, counterbalance, preset, seed, record = _study_table(c, st)
    robot = robot_tables(c, raw, methods)
    conditions = design_conditions(c, raw, tasks, methods, robot)
    poses = human_poses(c, raw, tasks)
    participants = participant_tables(c, raw, tasks, path.parent, groups="participant_groups" in raw)
    participants += participant_groups(c, raw, seed, {p.id for p in participants})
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
