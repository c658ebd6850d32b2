"""Same seed -> byte-identical frames and truth; another seed -> a different episode."""

import numpy as np
import pytest

from study.tasks import TASK_NAMES, make_task


def rollout(task, seed):
    rng = np.random.default_rng(seed)
    steps = [task.reset(seed, **task.collection_options(rng))]
    for _ in range(task.T - 1):
        steps.append(task.step(*task.random_action(rng)))
    return steps


def flatten(steps):
    out = []
    for s in steps:
        out += [s.images[c].tobytes() for c in sorted(s.images)]
        out += [s.truth.robot_belief.tobytes(), s.truth.human_belief.tobytes(), repr(s.truth.state),
                repr(s.truth.visible), s.message, s.query, s.robot_action]
    return out


@pytest.mark.parametrize("name", TASK_NAMES)
def test_same_seed_same_bytes_other_seed_differs(name):
    task = make_task(name)
    a = flatten(rollout(task, 11))
    b = flatten(rollout(make_task(name), 11))  # a fresh model and renderer: nothing carried over
    assert a == b
    c = flatten(rollout(task, 12))
    assert a != c
    task.close()
