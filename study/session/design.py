"""The query design of a session's task: the robot policy of each condition (built once per task,
over its live beliefs), the human's pose per episode, the extra columns and per-episode rows of the
results, and what session.json records of the design.

A protocol has a query design when it names query policies, policy conditions or human poses
(`Protocol.query_design`); without one a task runs its scripted policy over the protocol's
episodes at the default pose, and nothing here adds a column or a row. The information-gain maths
and the policies themselves are study.session.query_policy.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from leapt.live import LiveBelief
from study import names
from study.instrument.classifiers import Classifier
from study.session.dialogue import DialogueStep
from study.session.protocol.load import EpisodePlan, Protocol
from study.session.query_policy import (
    EPISODE_MEASURES,
    Decision,
    InformationGainPolicy,
    episode_measures,
    needs_ego,
    session_policy,
)
from study.tasks.base import Task
from study.tasks.robot import RobotPolicy
from study.tasks.types import Step

ROBOT_ROW_METHOD = names.ROBOT_ROWS  # the `method` of rows that measure the robot's behaviour, not a belief


class TaskDesign:
    """The query design of one participant in one task: a policy per condition (built once, over
    the task's LiveBeliefs), each episode's reset options, the extra columns and the episode rows."""

    def __init__(self, protocol: Protocol, task: Task, lives: dict[str, LiveBelief], world_clf: Classifier,
                 ego_classifier: Callable[[], Classifier] | None = None) -> None:
        """`ego_classifier` gives the task's ego classifier, asked for only when a condition's
        policy reads a method's visual perspective-taking (study.session.loaded_models caches it)."""
        self.protocol, self.task, self.lives, self.world_clf = protocol, task, lives, world_clf
        self.ego_classifier = ego_classifier
        self._policies: dict[str, RobotPolicy] = {}
        self._current: RobotPolicy | None = None
        self.exchanges: list[tuple[str | None, str | None, str]] = []

    def policy(self, plan: EpisodePlan) -> RobotPolicy:
        """The robot policy of `plan`'s condition (one object per condition, reset per episode)."""
        cond = plan.condition
        if cond.id not in self._policies:
            options = dict(cond.options.get(self.task.name, {}))
            ego = None
            if needs_ego(options):
                if self.ego_classifier is None:
                    raise ValueError(f"condition {cond.id!r} reads a method's belief and needs the ego classifier")
                ego = self.ego_classifier()
            self._policies[cond.id] = session_policy(self.task, options, self.lives, self.world_clf, ego)
        self.exchanges = []
        self._current = self._policies[cond.id]
        return self._current

    def reset_options(self, plan: EpisodePlan) -> dict[str, Any]:
        """The task's reset options for `plan`'s human pose ({} for the default pose)."""
        return dict(self.task.human_poses[plan.pose]) if plan.pose else {}

    def columns(self, plan: EpisodePlan) -> dict[str, str]:
        """The extra columns of `plan`'s rows (none without a query design)."""
        if not self.protocol.query_design:
            return {}
        return {"condition": plan.condition.id, "human_pose": plan.pose or "default"}

    def track(self, d: DialogueStep) -> Decision | None:
        """Note one dialogue step; returns the decision that led to it (None: scripted or reset)."""
        self.exchanges.append((d.query, d.action, d.step.message))
        policy = self._current
        if d.query is None or not isinstance(policy, InformationGainPolicy) or policy.last_decision is None:
            return None
        return policy.last_decision if policy.last_decision.t == d.step.t - 1 else None

    def episode_rows(self, plan: EpisodePlan, base: dict[str, str], last_step: Step,
                     values: dict[str, dict[str, float]], fmt: Callable[[float], str]) -> list[dict]:
        """The per-episode rows (with a query design): the robot's measures (method "robot") and
        each method's final robot-belief KL, at the episode's last step."""
        if not self.protocol.query_design:
            return []
        extra = {**base, **self.columns(plan), "episode": plan.episode, "step": last_step.t}
        robot = episode_measures(self.task, self.exchanges, last_step.truth.state)
        rows = [{**extra, "method": ROBOT_ROW_METHOD, "measure": k, "value": fmt(v)} for k, v in robot.items()]
        rows += [{**extra, "method": m, "measure": "final_robot_belief_kl", "value": fmt(v["robot_belief_kl"])}
                 for m, v in values.items()]
        return rows


def manifest_entries(protocol: Protocol) -> dict[str, Any]:
    """What session.json records of a query design: the conditions with their options, each
    participant's condition order and per task the human pose of every episode ({} without one)."""
    if not protocol.query_design:
        return {}
    people = []
    for i, spec in enumerate(protocol.participants):
        plans = {t: protocol.episode_plan(i, t) for t in protocol.tasks}
        people.append({"id": spec.id, "condition_order": [c.id for c in protocol.condition_order(i)],
                       "human_poses": {t: [p.pose or "default" for p in ps] for t, ps in plans.items()}})
    conditions = protocol.conditions or tuple(protocol.condition_order(0))
    return {"conditions": [{"id": c.id, "label": c.label, "options": c.options} for c in conditions],
            "human_poses": {t: list(p) for t, p in protocol.human_poses.items()},
            "episode_measures": list(EPISODE_MEASURES) + ["final_robot_belief_kl"],
            "design": people}


def needs_ego_classifier(protocol: Protocol) -> bool:
    """Whether any condition's policy reads a method's belief (the ego classifier must load)."""
    return any(needs_ego(opts) for c in protocol.condition_order(0) for opts in c.options.values())
