"""Scripted participants: truthful with variation off, the configured variation with it on."""

from __future__ import annotations

import math

import numpy as np
import pytest

from participants.base import AnswerOption, QueryPrompt
from participants.scripted import ScriptedParams, ScriptedParticipant

TOOLS = ["brown_cabinet", "white_cabinet", "brown_table", "white_table", "red_machine",
         "blue_machine"]
WHICH = tuple(
    [AnswerOption("nothing", "nothing", "n")]
    + [AnswerOption(f"tool:{t}", t, str(i + 1),
                    (f"type:{t.split('_')[1]}", f"colour:{t.split('_')[0]}"))
       for i, t in enumerate(TOOLS)]
    + [AnswerOption(f"type:{y}", y, y[0]) for y in ("cabinet", "table", "machine")]
    + [AnswerOption(f"colour:{c}", c, k) for c, k in
       (("brown", "b"), ("white", "w"), ("red", "r"), ("blue", "u"))]
)
WHERE = (
    AnswerOption("nothing", "nothing", "n"), AnswerOption("cannot_see", "cannot see", "x"),
    AnswerOption("aligned", "aligned", "a"),
    AnswerOption("left_small", "left small", "q", ("left_small",)),
    AnswerOption("right_medium", "right medium", "e"),
)


def which_prompt(i: int, tool: str, task: str = "fetch_tool") -> QueryPrompt:
    return QueryPrompt(task=task, episode=i // 5, step=i % 5, query="which", text="Which tool?",
                       options=WHICH, honest_answer=f"tool:{tool}")


def prompts(n: int) -> list[QueryPrompt]:
    return [which_prompt(i, TOOLS[i % 6]) for i in range(n)]


def test_variation_off_answers_are_the_ground_truth():
    p = ScriptedParticipant("P01", ScriptedParams(seed=4))
    for pr in prompts(300):
        assert p.answer(pr).symbol == pr.honest_answer
    cannot = QueryPrompt("table_assembly", 0, 1, "where", "Where?", WHERE, "cannot_see")
    assert p.answer(cannot).symbol == "cannot_see"


def test_cannot_see_is_said_even_by_an_error_prone_participant():
    p = ScriptedParticipant("P01", ScriptedParams(seed=1, error_rate=1.0, coarse_rate=1.0))
    for step in range(50):
        cannot = QueryPrompt("table_assembly", 0, step, "where", "Where?", WHERE, "cannot_see")
        assert p.answer(cannot).symbol == "cannot_see"


def test_same_seed_same_answers_and_times_different_seed_differs():
    params = ScriptedParams(seed=7, error_rate=0.2, coarse_rate=0.3)
    a = [ScriptedParticipant("A", params).answer(pr) for pr in prompts(200)]
    b_part = ScriptedParticipant("B", params)
    b = [b_part.answer(pr) for pr in reversed(prompts(200))][::-1]  # order does not matter
    assert a == b
    c = [ScriptedParticipant("C", ScriptedParams(seed=8, error_rate=0.2, coarse_rate=0.3)).answer(pr)
         for pr in prompts(200)]
    assert [x.response_time for x in a] != [x.response_time for x in c]
    assert [x.symbol for x in a] != [x.symbol for x in c]


@pytest.mark.parametrize("error_rate,coarse_rate", [(0.2, 0.3), (0.05, 0.6)])
def test_configured_error_rate_and_granularity(error_rate, coarse_rate):
    n = 4000
    p = ScriptedParticipant("P", ScriptedParams(seed=3, error_rate=error_rate, coarse_rate=coarse_rate))
    wrong = coarse = 0
    for pr in prompts(n):
        got = p.answer(pr).symbol
        if got == pr.honest_answer:
            continue
        opt = pr.option(pr.honest_answer)
        assert got != "nothing"
        if got in opt.coarser:
            coarse += 1
        else:
            wrong += 1
    # errors are drawn first; an error may by chance land on a coarser answer of the honest one
    n_other = len(WHICH) - 2  # all options but the honest one and "nothing"
    p_err_coarse = error_rate * 2 / n_other
    p_wrong = error_rate - p_err_coarse
    p_coarse = (1 - error_rate) * coarse_rate + p_err_coarse
    tol = 4 * math.sqrt(0.25 / n)
    assert abs(wrong / n - p_wrong) < tol
    assert abs(coarse / n - p_coarse) < tol


def test_wrong_answers_are_uniform_over_the_other_options_but_nothing():
    n = 2400
    p = ScriptedParticipant("P", ScriptedParams(seed=2, error_rate=1.0))
    counts: dict[str, int] = {}
    for i in range(n):
        got = p.answer(which_prompt(i, "brown_cabinet")).symbol
        counts[got] = counts.get(got, 0) + 1
    others = {o.symbol for o in WHICH} - {"nothing", "tool:brown_cabinet"}
    assert set(counts) == others
    expected = n / len(others)
    assert all(abs(c - expected) < 4 * math.sqrt(expected) for c in counts.values()), counts


def test_coarse_answers_pick_among_the_coarser_options():
    p = ScriptedParticipant("P", ScriptedParams(seed=5, coarse_rate=1.0))
    got = {p.answer(pr).symbol for pr in prompts(600) if pr.honest_answer == "tool:red_machine"}
    assert got == {"type:machine", "colour:red"}
    # an answer without coarser options is given as is
    pr = QueryPrompt("table_assembly", 0, 1, "where", "Where?", WHERE, "right_medium")
    assert p.answer(pr).symbol == "right_medium"


def test_response_times_are_log_normal_with_the_configured_median():
    p = ScriptedParticipant("P", ScriptedParams(seed=9, rt_median=2.0, rt_sigma=0.3, rt_min=0.0))
    log_rt = np.log([p.answer(pr).response_time for pr in prompts(3000)])
    assert abs(np.median(log_rt) - math.log(2.0)) < 0.03
    assert abs(log_rt.std() - 0.3) < 0.02
    floor = ScriptedParticipant("P", ScriptedParams(seed=9, rt_median=0.1, rt_min=0.25))
    assert min(floor.answer(pr).response_time for pr in prompts(100)) == 0.25


def test_individual_parameters_differ_between_people_and_repeat_per_seed():
    people = [ScriptedParams.individual(s) for s in range(12)]
    assert len({x.rt_median for x in people}) == 12
    assert ScriptedParams.individual(3) == ScriptedParams.individual(3)
    assert all(0 <= x.error_rate < 0.2 and 0 <= x.coarse_rate < 0.4 for x in people)
    with pytest.raises(ValueError, match="error_rate"):
        ScriptedParams(error_rate=1.5)


def _d_bin(d: float) -> str:
    """The Table-Assembly answer for offset d, computed here from the issue's bins."""
    mag = abs(d)
    if mag < 0.02 - 1e-9:
        return "aligned"
    size = "small" if mag < 0.08 - 1e-9 else "medium" if mag < 0.16 - 1e-9 else "large"
    return f"{'right' if d > 0 else 'left'}_{size}"


@pytest.mark.parametrize("human", [(0.0, 0.45), (0.0, 1.3)])  # a low seat sees the hole, a high one not
def test_answers_on_the_real_table_task_are_its_ground_truth(human):
    from study.tasks import make_task

    task = make_task("table_assembly")
    person = ScriptedParticipant("P01", ScriptedParams(seed=6))
    seen = set()
    for episode in range(3):
        step = task.reset(seed=50 + episode, human=human)
        for action in ["idle", "table_right", "table_left", "table_left", "idle"]:
            prompt = task.prompt("where", episode=episode)
            truth = step.truth
            want = _d_bin(truth.state["d"]) if truth.visible["human"] else "cannot_see"
            got = person.answer(prompt).symbol
            assert got == want, (episode, step.t, truth.state, truth.visible)
            seen.add(got)
            step = task.step(action, query="where", answer=got)
    task.close()
    assert ("cannot_see" in seen) == (human[1] > 1.0)


def test_answers_on_the_real_fetch_task_are_its_ground_truth():
    from study.tasks import make_task

    task = make_task("fetch_tool")
    person = ScriptedParticipant("P01", ScriptedParams(seed=6))
    tools = set()
    for episode in range(6):
        step = task.reset(seed=70 + episode)
        tool = step.truth.state["instruction"]
        tools.add(tool)
        for query in ["colour", "type", "which", "none"]:
            knows = step.truth.human_belief.max() == 1.0
            colour, kind = tool.split("_")
            want = {"colour": f"colour:{colour}", "type": f"type:{kind}", "which": f"tool:{tool}",
                    "none": "nothing"}[query] if knows else "nothing"
            got = person.answer(task.prompt(query, episode=episode)).symbol
            assert got == want
            step = task.step("idle", query=query, answer=got)
    task.close()
    assert len(tools) >= 3
