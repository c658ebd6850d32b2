"""Ground-truth beliefs equal hand-computed posteriors in named scenarios, every query/answer type."""

import numpy as np
import pytest

from study.tasks import make_task
from study.tasks.fetch_tool import TOOLS
from study.tasks.table_assembly import BIN_CLASSES, HOLE_VALUES


def dist(classes, support):
    """Uniform over the named classes."""
    p = np.array([c in support for c in classes], dtype=float)
    return p / p.sum()


@pytest.fixture(scope="module")
def fetch():
    t = make_task("fetch_tool")
    yield t
    t.close()


@pytest.fixture(scope="module")
def table():
    t = make_task("table_assembly")
    yield t
    t.close()


@pytest.fixture(scope="module")
def boxes():
    t = make_task("false_belief")
    yield t
    t.close()


# ---- Fetch-Tool ------------------------------------------------------------------------------
WHITE_TABLE = TOOLS.index("white_table")


@pytest.mark.parametrize(
    "answers, support",
    [
        ([], TOOLS),
        (["nothing"], TOOLS),
        (["colour:brown"], {"brown_cabinet", "brown_table"}),
        (["colour:white"], {"white_cabinet", "white_table"}),
        (["colour:red"], {"red_machine"}),
        (["type:machine"], {"red_machine", "blue_machine"}),
        (["type:cabinet"], {"brown_cabinet", "white_cabinet"}),
        (["colour:brown", "type:table"], {"brown_table"}),
        (["tool:blue_machine"], {"blue_machine"}),
        # a participant who contradicts themselves: the robot trusts the latest answer
        (["colour:brown", "type:machine"], {"red_machine", "blue_machine"}),
    ],
)
def test_fetch_robot_posterior(fetch, answers, support):
    fetch.reset(0, instruction=WHITE_TABLE)
    step = None
    for a in answers:
        query = {"colour": "colour", "type": "type", "tool": "which", "nothing": "colour"}[a.split(":")[0]]
        step = fetch.step("idle", query, a)
    truth = (step or fetch.reset(0, instruction=WHITE_TABLE)).truth
    np.testing.assert_allclose(truth.robot_belief, dist(TOOLS, support))
    # The human sits at the screen: they know the tool whatever the robot was told.
    np.testing.assert_allclose(truth.human_belief, np.eye(6)[WHITE_TABLE])


def test_fetch_honest_answers_from_the_human_seat(fetch):
    fetch.reset(0, instruction=WHITE_TABLE)
    assert fetch.honest_answer("none") == "nothing"
    assert fetch.honest_answer("which") == "tool:white_table"
    assert fetch.honest_answer("type") == "type:table"
    assert fetch.honest_answer("colour") == "colour:white"


def test_fetch_swapped_roles_robot_knows_human_does_not(fetch):
    step = fetch.reset(0, instruction=WHITE_TABLE, swap_roles=True)
    np.testing.assert_allclose(step.truth.robot_belief, np.eye(6)[WHITE_TABLE])
    np.testing.assert_allclose(step.truth.human_belief, np.full(6, 1 / 6))
    assert fetch.honest_answer("colour") == "nothing"


def test_fetch_rejects_an_answer_that_does_not_fit_the_query(fetch):
    fetch.reset(0)
    with pytest.raises(ValueError, match="not an answer to query 'type'"):
        fetch.step("idle", "type", "colour:red")


# ---- Table-Assembly ---------------------------------------------------------------------------
def bins(d_support):
    """Belief over bins from a uniform belief over the given d values."""
    from study.tasks.table_assembly import d_bin

    p = np.zeros(len(BIN_CLASSES))
    for d in d_support:
        p[BIN_CLASSES.index(d_bin(d))] += 1 / len(d_support)
    return p


def test_table_prior_is_uniform_over_hole_positions(table):
    step = table.reset(0, hole=9, table_x=0.0, human=(0.0, 1.3), robot=(0.0, 1.3))
    expected = np.array([3, 2, 1, 1, 1, 2, 3]) / 13  # d = hole - 0 over 13 holes, binned
    np.testing.assert_allclose(step.truth.robot_belief, expected)
    np.testing.assert_allclose(step.truth.fine["robot"], np.full(13, 1 / 13))


@pytest.mark.parametrize(
    "answer, action, d_support",
    [
        ("right_medium", "idle", [0.08, 0.12]),
        ("right_medium", "table_right", [0.04, 0.08]),  # answered, then the table moved +0.04
        ("left_large", "idle", [-0.24, -0.20, -0.16]),
        ("left_small", "table_left", [0.0]),
        ("aligned", "idle", [0.0]),
        ("right_small", "idle", [0.04]),
        ("cannot_see", "idle", list(np.round(HOLE_VALUES, 2))),
    ],
)
def test_table_robot_posterior(table, answer, action, d_support):
    table.reset(0, hole=9, table_x=0.0, human=(0.0, 1.3), robot=(0.0, 1.3))
    step = table.step(action, "where", answer)
    np.testing.assert_allclose(step.truth.robot_belief, bins(d_support), atol=1e-12)
    fine = dict(zip(np.round(step.truth.fine["d_values"], 2), step.truth.fine["robot"], strict=True))
    for d in d_support:
        assert fine[round(d, 2)] == pytest.approx(1 / len(d_support))


def test_table_two_answers_intersect(table):
    table.reset(0, hole=9, table_x=0.0, human=(0.0, 1.3), robot=(0.0, 1.3))
    table.step("table_right", "where", "right_medium")  # holes {0.08, 0.12}; table now 0.04
    step = table.step("idle", "where", "right_medium")  # d in {0.08, 0.12} -> holes {0.12, 0.16}
    np.testing.assert_allclose(step.truth.robot_belief, bins([0.08]))  # only hole 0.12 fits both


def test_table_low_human_answers_honestly_and_knows(table):
    step = table.reset(0, hole=9, table_x=0.0, human=(0.0, 0.45))
    assert table.honest_answer("where") == "right_medium"  # d = 0.12
    np.testing.assert_allclose(step.truth.human_belief, np.eye(7)[BIN_CLASSES.index("right_medium")])
    table.reset(0, hole=6, table_x=0.0, human=(0.0, 0.45))
    assert table.honest_answer("where") == "aligned"


def test_table_high_human_cannot_see(table):
    step = table.reset(0, hole=9, table_x=0.0, human=(0.0, 1.3))
    assert table.honest_answer("where") == "cannot_see"
    np.testing.assert_allclose(step.truth.human_belief, np.array([3, 2, 1, 1, 1, 2, 3]) / 13)


def test_table_push_down_seats_only_when_aligned(table):
    table.reset(0, hole=7, table_x=0.0)
    assert not table.step("push_down").truth.state["assembled"]
    assert table.step("table_right").truth.state["d"] == 0.0
    assert table.step("push_down").truth.state["assembled"]


def test_table_failed_push_rules_out_the_hole_under_the_peg(table):
    table.reset(0, hole=9, table_x=0.0, human=(0.0, 1.3), robot=(0.0, 1.3))
    # a coarse "right_small" the robot reads as d = 0.04; it moves there and pushes
    table.step("table_right", "where", "right_small")  # hole 0.04 believed; table now 0.04
    step = table.step("push_down")
    assert not step.truth.state["assembled"]
    fine = dict(zip(np.round(step.truth.fine["d_values"], 2), step.truth.fine["robot"], strict=True))
    assert fine[0.0] == 0.0  # the hole is not under the peg
    # the answer it cannot explain is dropped: every other hole is possible again, uniformly
    assert sum(v > 0 for v in fine.values()) == len(HOLE_VALUES) - 1
    np.testing.assert_allclose(sorted(set(np.round([v for v in fine.values() if v > 0], 12))),
                               [1 / (len(HOLE_VALUES) - 1)])
    # a later answer then locates it
    step = table.step("idle", "where", "right_medium")
    np.testing.assert_allclose(step.truth.robot_belief, bins([0.08, 0.12]), atol=1e-12)


# ---- False-Belief -----------------------------------------------------------------------------
@pytest.mark.parametrize("switched", [False, True])
def test_false_belief_human_keeps_what_they_saw(boxes, switched):
    step = boxes.reset(0, drill_box="red", red_side=0)
    np.testing.assert_allclose(step.truth.human_belief, [1.0, 0.0])  # saw the drill on the left
    for t in range(boxes.T - 1):
        step = boxes.step("swap_boxes" if switched and t == 1 else "idle")
    np.testing.assert_allclose(step.truth.human_belief, [1.0, 0.0])  # away during any swap
    np.testing.assert_allclose(step.truth.robot_belief, [0.5, 0.5])  # the robot never saw inside
    assert step.truth.label == (1 if switched else 0)


def test_false_belief_robot_that_looked_tracks_its_own_swap(boxes):
    step = boxes.reset(0, drill_box="green", red_side=0, robot_pose="front")
    np.testing.assert_allclose(step.truth.robot_belief, [0.0, 1.0])  # green on the right
    step = boxes.step("move_behind")
    step = boxes.step("swap_boxes")
    np.testing.assert_allclose(step.truth.robot_belief, [1.0, 0.0])  # the green box is now left


def test_false_belief_present_human_follows_the_swap(boxes):
    boxes.reset(0, drill_box="red", red_side=0, human_schedule=("front",) * 5)
    step = boxes.step("swap_boxes")
    np.testing.assert_allclose(step.truth.human_belief, [0.0, 1.0])
