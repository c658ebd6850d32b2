"""One episode of robot-participant dialogue, and its results rows.

Per step: the robot policy picks (action, query); if it asks, the task builds the human seat's
prompt and the participant answers; the task steps with that answer. One row per step.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any

from participants.base import Participant
from study import results
from study.tasks.base import Task
from study.tasks.robot import RobotPolicy
from study.tasks.types import Step


def session_episode_seed(seed: int, episode: int) -> int:
    """The task seed of ``episode`` in a session seeded ``seed``."""
    return 1000 * seed + episode


@dataclass(frozen=True)
class DialogueStep:
    """One step of an episode and the exchange that led to it (none at the reset step)."""

    step: Step
    query: str | None  # None at reset; "none" when the robot asked nothing
    action: str | None
    response_time: float | None
    honest_answer: str | None


def dialogue_steps(task: Task, policy: RobotPolicy, participant: Participant, episode: int,
                   seed: int, options: dict[str, Any] | None = None) -> Iterator[DialogueStep]:
    """The steps of one episode of ``task`` (reset with ``seed`` and the task's reset ``options``,
    e.g. the human's pose), the reset step first.

    Per step the policy picks (action, query); if it asks, the task builds the human seat's
    prompt and the participant answers; the task steps with that answer. The policy acts on a
    step only after the caller has handled it (a generator), so a policy may read beliefs the
    caller updated with that step.
    """
    step = task.reset(seed=seed, **(options or {}))
    policy.reset()
    yield DialogueStep(step, None, None, None, None)
    while not step.done:
        action, query = policy.act(step)
        rt: float | None = None
        honest: str | None = None
        answer: str | None = None
        if query != "none":
            prompt = task.prompt(query, episode=episode)
            response = participant.answer(prompt)
            answer, rt, honest = response.symbol, response.response_time, prompt.honest_answer
        step = task.step(action, query=query, answer=answer)
        participant.robot_did(action, step.done)  # a live participant is told what the robot did
        yield DialogueStep(step, query, action, rt, honest)


def exchange_columns(d: DialogueStep, fmt: Callable[[float], str] = repr) -> dict[str, str]:
    """The `study.results.DIALOGUE_FIELDS` of one step as text (all empty where nothing was asked); `fmt`
    writes the response time."""
    if d.query in (None, "none"):
        return dict.fromkeys(results.DIALOGUE_FIELDS, "")
    return {"query": d.query, "answer": d.step.message, "honest_answer": d.honest_answer or "",
            "response_time": "" if d.response_time is None else fmt(d.response_time)}


def trial_columns(d: DialogueStep, fmt: Callable[[float], str] = repr) -> dict[str, str] | None:
    """The exchange's own columns of `study.results.TRIAL_FIELDS` (step, query, answer, honest
    answer, whether they agree, response time); None where the robot asked nothing."""
    if d.query in (None, "none"):
        return None
    talk = exchange_columns(d, fmt)
    return {"step": str(d.step.t), **talk, "agree": str(talk["answer"] == talk["honest_answer"])}


def run_dialogue_episode(task: Task, policy: RobotPolicy, participant: Participant, episode: int,
                         seed: int) -> list[dict]:
    """Run one episode of ``task`` (reset with ``seed``); rows as in :data:`study.results.DIALOGUE_LOG_FIELDS`.

    ``response_time`` and ``honest_answer`` are None on steps where the robot asks nothing.
    """
    return [{"participant": participant.participant_id, "task": task.name, "episode": episode,
             "step": d.step.t, "query": d.query, "answer": d.step.message, "response_time": d.response_time,
             "honest_answer": d.honest_answer, "robot_action": d.action}
            for d in dialogue_steps(task, policy, participant, episode, seed) if d.query is not None]


def write_rows(path: str | os.PathLike[str], rows: Iterable[dict]) -> None:
    """Append rows to a CSV (header written when the file is new); flushed and fsynced."""
    results.append_rows(path, rows, results.DIALOGUE_LOG_FIELDS)


def run_episodes(task: Task, policy: RobotPolicy, participant: Participant, seeds: list[int],
                 csv_path: str | os.PathLike[str] | None = None) -> list[dict]:
    """Episodes 0..len(seeds)-1 of one participant; each finished episode's rows are appended to
    ``csv_path`` (when given) before the next begins."""
    rows: list[dict] = []
    for episode, seed in enumerate(seeds):
        ep_rows = run_dialogue_episode(task, policy, participant, episode, seed)
        if csv_path is not None:
            write_rows(csv_path, ep_rows)
        rows.extend(ep_rows)
    return rows
