"""The evaluation's test conditions: each test episode's plan and its play with honest answers.

Test plans walk each task's hidden states in whole blocks (`Task.test_block`), every block in its
own seeded order: any whole number of blocks holds every hidden state equally often, so a figure
never depends on which states a seed happened to draw.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from study.tasks import seed_key, task_class
from study.tasks.base import Step, Task, TestPlan


def block_size(task_name: str) -> int:
    """How many episodes one whole block of the task's hidden states takes."""
    return len(task_class(task_name).test_block())


def whole_blocks(task_name: str, episodes: int) -> int:
    """`episodes` rounded up to whole blocks of the task (at least one block)."""
    n = block_size(task_name)
    return max(1, math.ceil(episodes / n)) * n


def episode_plan(task_name: str, episode: int, seed: int) -> TestPlan:
    """The paper's test condition for `episode`: cell ``episode % n`` of block ``episode // n`` in
    that block's seeded order (n = the task's block size), seeded by the task's own key."""
    cls = task_class(task_name)
    cells = cls.test_block()
    block, position = divmod(episode, len(cells))
    key = 1000 + seed_key(task_name)
    order = np.random.default_rng(np.random.SeedSequence([seed, key, 7919, block])).permutation(len(cells))
    reset_seed = int(np.random.SeedSequence([seed, key, episode]).generate_state(1)[0])
    return cls.test_plan(cells[int(order[position])], reset_seed)


@dataclass
class Record:
    """A step of the real episode and what the robot did next."""

    step: Step
    arrays: dict
    action: str | None = None
    query: str | None = None
    answer: str | None = None


def run_world(task: Task, plan: TestPlan) -> list[Record]:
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
