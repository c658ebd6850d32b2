"""Study protocols: a TOML file naming the study's tasks, methods, participants and seeds.

Everything is validated before any work starts; every error names the file, the key and the fix
and reaches the user as a :class:`study.errors.UserError` (exit code 2).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from study import names
from study.session.dialogue import session_episode_seed
from study.session.protocol.checks import MAX_SEED, Checker, id_problem
from study.session.protocol.participant_table import ParticipantSpec
from study.session.protocol.robot_table import Condition, human_poses, robot_tables
from study.session.protocol.robot_table import conditions as design_conditions
from study.session.protocol.schema import (
    MAX_EPISODES,
    MAX_PARTICLES,
    RECORD_MODES,
    StudyTable,
    check_schema,
)

METHODS = names.METHODS
__all__ = ["MAX_EPISODES", "MAX_PARTICLES", "MAX_SEED", "METHODS", "RECORD_MODES", "EpisodePlan", "Protocol",
           "id_problem", "load_protocol", "williams_orders"]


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
class Protocol(StudyTable):
    """A validated protocol: the [study] table's values (:class:`StudyTable`) and the rest."""

    path: Path
    sha256: str
    robot: dict[str, dict[str, Any]]
    participants: tuple[ParticipantSpec, ...]
    raw: dict
    conditions: tuple[Condition, ...] = ()  # the robot-policy factor ([[robot.conditions]]); () = none
    human_poses: dict[str, tuple[str, ...]] = field(default_factory=dict)  # [human_poses], cycled per episode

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


def load_protocol(path: str | Path) -> Protocol:
    """Read and validate a protocol file: the schema (`study.session.protocol.schema`, which
    imports nothing heavy), then the tables the tasks declare, with the task classes."""
    schema = check_schema(path)
    path, raw, st = schema.path, schema.raw, schema.study
    c = Checker(path)
    robot = robot_tables(c, raw, st.methods)
    conditions = design_conditions(c, raw, st.tasks, st.methods, robot)
    poses = human_poses(c, raw, st.tasks)
    designed = conditions or poses or any(o.get("policy", "scripted") != "scripted" for o in robot.values())
    replayed = [p.id for p in schema.participants if p.kind == "keylog"]
    if designed and replayed:
        raise c.fail("participants", f"key-log participants ({', '.join(replayed[:3])}) cannot take part in a study "
                     "with query policies, policy conditions or varied human poses (their logs answer the scripted "
                     "robot at the default poses)", "use scripted participants or remove those options")
    return Protocol(
        **vars(st), path=path, sha256=hashlib.sha256(schema.data).hexdigest(),
        robot={t: robot.get(t, {}) for t in st.tasks}, participants=schema.participants, raw=raw,
        conditions=conditions, human_poses=poses,
    )
