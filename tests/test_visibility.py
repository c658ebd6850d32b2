"""Visibility is measured from segmentation renders and flips where the geometry says it must."""

import pytest

from study.tasks import make_task


def test_fetch_screen_seen_from_the_human_seat_only():
    task = make_task("fetch_tool")
    step = task.reset(0)
    assert step.truth.visible == {"robot": False, "human": True}
    step = task.step("switch_seats")
    assert step.truth.visible == {"robot": True, "human": False}
    task.close()


@pytest.mark.parametrize("z, seen", [(0.45, True), (0.6, True), (1.25, False), (1.35, False)])
def test_table_hole_seen_from_low_positions_only(z, seen):
    task = make_task("table_assembly")
    step = task.reset(0, hole=6, table_x=0.0, human=(0.0, z), robot=(0.0, z))
    assert step.truth.visible == {"robot": seen, "human": seen}
    task.close()


def test_table_moving_down_reveals_the_hole():
    task = make_task("table_assembly")
    task.reset(0, hole=6, table_x=0.0, robot=(0.0, 1.3))
    seen = [task.step("move_down").truth.visible["robot"] for _ in range(9)]
    assert seen[0] is False and seen[-1] is True
    assert seen == sorted(seen)  # once low enough, it stays visible
    task.close()


def test_false_belief_drill_seen_from_the_front_only():
    task = make_task("false_belief")
    step = task.reset(0, robot_pose="behind")
    assert step.truth.visible == {"robot": False, "human": True}
    step = task.step("move_front")  # the human walks away on this step
    assert step.truth.visible == {"robot": True, "human": False}
    task.close()
