"""Robot policies: their decisions from the answers alone, and whole dialogues on the real tasks."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from participants.scripted import ScriptedParams, ScriptedParticipant
from study.results import DIALOGUE_LOG_FIELDS as ROW_FIELDS
from study.session.dialogue import run_dialogue_episode
from study.tasks import make_policy, make_task
from study.tasks.fetch_tool_policy import FetchToolPolicy
from study.tasks.table_assembly_policy import TableAssemblyPolicy

TOOLS = ("brown_cabinet", "white_cabinet", "brown_table", "white_table", "red_machine",
         "blue_machine")


def run(policy, messages: list[str]) -> list[tuple[str, str]]:
    policy.reset()
    return [policy.act(SimpleNamespace(message=m)) for m in messages]


def test_fetch_asks_colour_then_type_until_one_tool_is_left():
    p = FetchToolPolicy(TOOLS)
    assert run(p, ["nothing", "colour:brown", "type:cabinet", "nothing"]) == [
        ("idle", "colour"), ("idle", "type"), ("fetch:brown_cabinet", "none"), ("idle", "none")]
    assert run(p, ["nothing", "colour:red"]) == [("idle", "colour"), ("fetch:red_machine", "none")]
    assert run(p, ["nothing", "tool:white_table"]) == [("idle", "colour"), ("fetch:white_table", "none")]
    # "nothing" carries no information: try the other query, then come back
    assert run(p, ["nothing", "nothing", "nothing"]) == [
        ("idle", "colour"), ("idle", "type"), ("idle", "colour")]
    # a machine answer leaves two colours: colour is asked although it was asked already
    assert run(p, ["nothing", "type:machine", "colour:blue"])[1:] == [
        ("idle", "colour"), ("fetch:blue_machine", "none")]


def test_fetch_policy_order_and_contradictions():
    p = FetchToolPolicy(TOOLS, order=("type", "colour"))
    assert run(p, ["nothing", "type:table", "colour:white"]) == [
        ("idle", "type"), ("idle", "colour"), ("fetch:white_table", "none")]
    # brown, then "machine" (no brown machine): the latest answer wins
    assert run(FetchToolPolicy(TOOLS), ["nothing", "colour:brown", "type:machine"])[2] == (
        "idle", "colour")
    with pytest.raises(ValueError, match="unknown query"):
        FetchToolPolicy(TOOLS, order=("size",))


def test_table_policy_moves_toward_the_hole_and_pushes_when_aligned():
    p = TableAssemblyPolicy()
    # answers lag the robot's moves by one step: "small" after a move means aligned now
    assert run(p, ["nothing", "right_medium", "right_medium", "right_small", "nothing"]) == [
        ("idle", "where"), ("table_right", "where"), ("table_right", "where"),
        ("push_down", "none"), ("idle", "none")]
    assert run(p, ["nothing", "aligned"]) == [("idle", "where"), ("push_down", "none")]
    assert run(p, ["nothing", "cannot_see", "left_large"]) == [
        ("idle", "where"), ("idle", "where"), ("table_left", "where")]
    # consistent answers about a hole one step left: move once, then push (the second answer
    # describes the world before that move)
    assert run(p, ["nothing", "left_small", "left_small"]) == [
        ("idle", "where"), ("table_left", "where"), ("push_down", "none")]
    # "aligned" about the world before a move: the move overshot, so move back
    assert run(p, ["nothing", "left_small", "aligned"])[2] == ("table_right", "where")
    # "cannot_see" while moving: idle and ask again (the rule)
    assert run(p, ["nothing", "right_large", "cannot_see"])[2] == ("idle", "where")


def test_table_policy_asks_again_after_a_push_that_did_not_seat():
    def step(message: str, assembled: bool):
        return SimpleNamespace(message=message, truth=SimpleNamespace(state={"assembled": assembled}))

    p = TableAssemblyPolicy()
    p.reset()
    assert p.act(step("nothing", False)) == ("idle", "where")
    assert p.act(step("aligned", False)) == ("push_down", "none")
    # not seated: the hole is not under the peg, so the robot asks where it is and moves there
    assert p.act(step("none", False)) == ("idle", "where")
    assert 0 not in p.possible
    assert p.act(step("right_medium", False)) == ("table_right", "where")
    # a seated table ends the dialogue
    p.reset()
    p.act(step("nothing", False))
    p.act(step("aligned", False))
    assert p.act(step("none", True)) == ("idle", "none")


def test_make_policy_checks_its_parameters():
    task = make_task("fetch_tool")
    assert make_policy(task, order=["type", "colour"]).order == ("type", "colour")
    with pytest.raises(ValueError, match="unknown fetch_tool policy parameter"):
        make_policy(task, speed=2)
    with pytest.raises(ValueError, match="no robot policy"):
        make_policy("false_belief")
    task.close()


def test_fetch_tool_dialogue_fetches_the_instructed_tool():
    task = make_task("fetch_tool")
    policy = make_policy(task)
    person = ScriptedParticipant("P01", ScriptedParams(seed=1))
    fetched = set()
    for episode in range(8):
        rows = run_dialogue_episode(task, policy, person, episode, seed=100 + episode)
        assert [tuple(r) for r in rows] == [ROW_FIELDS] * (task.T - 1)
        assert [r["step"] for r in rows] == list(range(1, task.T))
        assert task.fetched == task.truth({"robot": False, "human": False}).state["instruction"]
        assert all(r["answer"] == r["honest_answer"] for r in rows if r["query"] != "none")
        fetched.add(task.fetched)
    assert len(fetched) >= 3  # not one tool by chance
    task.close()


def test_table_assembly_dialogue_assembles_when_reachable():
    task = make_task("table_assembly")
    policy = make_policy(task)
    person = ScriptedParticipant("P01", ScriptedParams(seed=1))
    reachable = 0
    for episode in range(8):
        d0 = task.reset(seed=200 + episode).truth.state["d"]
        rows = run_dialogue_episode(task, policy, person, episode, seed=200 + episode)
        state = task.truth({"robot": False, "human": False}).state
        # one idle step to hear the first answer, one move per step, then push down
        if round(abs(d0) / 0.04) + 2 <= task.T - 1:
            reachable += 1
            assert state["assembled"], (episode, d0, rows)
            assert rows[-1]["robot_action"] in ("idle", "push_down")
        assert sum(r["robot_action"] == "push_down" for r in rows) <= 1
    assert reachable >= 4
    task.close()
