"""Training data covers the test (the science issue): balanced hidden states, the test poses for
both agents, answers at about the test's rate, and held-out evaluation episodes disjoint by seed."""

from __future__ import annotations

import numpy as np
import pytest

from study.collect import collect_arrays, default_episodes, episode_start
from study.evaluation.plans import episode_plan
from study.session.dialogue import session_episode_seed
from study.tasks import TASK_NAMES, make_task


@pytest.mark.parametrize("name", TASK_NAMES)
def test_evaluation_and_session_episodes_are_disjoint_from_training_by_seed(name):
    task = make_task(name)
    try:
        train = {episode_start(task, 0, e)[2] for e in range(default_episodes(name))}
    finally:
        task.close()
    assert len(train) == default_episodes(name)  # no repeated training episode either
    evaluation = {episode_plan(name, e, s).reset_seed for e in range(200) for s in range(3)}
    sessions = {session_episode_seed(s, e) for s in range(100) for e in range(100)}
    assert not train & evaluation
    assert not train & sessions


@pytest.fixture(scope="module")
def small_sets():
    return {name: collect_arrays(name, episodes=42, seed=3, progress=False) for name in TASK_NAMES}


@pytest.mark.parametrize("name", TASK_NAMES)
def test_hidden_state_is_balanced_by_episode_index(small_sets, name):
    ds = small_sets[name]
    key = next(k for k in ds.arrays if k.startswith("label_"))
    counts = np.bincount(ds.arrays[key][:, 0], minlength=len(ds.manifest["label_classes"]))
    assert counts.min() >= 42 // len(counts) - 1, counts  # every class starts equally often


def test_fetch_tool_answers_and_both_seats(small_sets):
    ds = small_sets["fetch_tool"]
    nothing = np.zeros(ds.arrays["message"].shape[-1])
    nothing[0] = 1
    answered = (ds.arrays["message"][:, 1:] != nothing).any(-1).mean()
    assert 0.45 <= answered <= 0.8, answered
    near_y = -0.55
    robot_y = ds.arrays["robot_pose"][:, :, 1]  # pose vector: eye xyz first
    assert (np.abs(robot_y - near_y) < 0.1).any() and (np.abs(robot_y - 0.85) < 0.1).any()


def test_table_assembly_robot_takes_the_human_test_seat(small_sets):
    ds = small_sets["table_assembly"]
    pose = ds.arrays["robot_pose"]
    at_human_seat = (np.abs(pose[..., 1] + 0.8) < 1e-6) & (np.abs(pose[..., 2] - 0.45) < 1e-6)
    assert at_human_seat.any()
    assert ds.manifest["episode_kinds"].get("session", 0) > 0 and ds.manifest["episode_kinds"].get("random", 0) > 0


def test_false_belief_swap_is_an_action_in_training_and_test(small_sets):
    ds = small_sets["false_belief"]
    swap = ds.arrays["prev_action"][..., 1] == 1  # robot_actions[1] == "swap_boxes"
    assert swap.any()
    task = make_task("false_belief")
    try:
        assert task.robot_actions[1] == "swap_boxes"
        plan = next(p for p in (episode_plan("false_belief", e, 0) for e in range(8)) if p.condition == "switched")
        assert plan.swap_at is not None and "switch_at" not in plan.options
    finally:
        task.close()
