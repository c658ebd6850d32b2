"""The evaluation's test conditions: each test episode's plan and its play with honest answers."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from study.tasks import task_class, task_names
from study.tasks.base import TestPlan


def episode_plan(task_name: str, episode: int, seed: int) -> TestPlan:
    """The paper's test condition for `episode` (balanced over the hidden states by the task)."""
    if task_name not in task_names():
        raise ValueError(f"unknown task {task_name!r}; expected one of {list(task_names())}")
    reset_seed = int(np.random.SeedSequence([seed, 1000 + task_names().index(task_name), episode]).generate_state(1)[0])
    return task_class(task_name).test_plan(episode, reset_seed)


@dataclass
class Record:
    """A step of the real episode and what the robot did next."""

    step: Any
    arrays: dict
    action: str | None = None
    query: str | None = None
    answer: str | None = None


def run_world(task: Any, plan: TestPlan) -> list[Record]:
    """Play the test episode with honest answers (the methods only watch); returns its steps."""
    step = task.reset(plan.reset_seed, **plan.options)
    records = [Record(step, task.step_arrays(step))]
    act = task.test_actor(plan)
    while not step.done:
        action, query = act(step)
        answer = task.honest_answer(query)
        records[-1].action, records[-1].query, records[-1].answer = action, query, answer
        step = task.step(action, query, answer)
        records.append(Record(step, task.step_arrays(step)))
    return records
