"""Information-gain query policies: the formula against hand-computed cases with exact
beliefs, the answer model against the scripted participants, the policies' choices, the protocol
options (their errors: test_reliability_protocol.py), and one tiny end-to-end session (results,
manifest, report section, recording)."""

from __future__ import annotations

import inspect
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from participants.base import QueryPrompt
from participants.scripted import ScriptedParams, ScriptedParticipant
from study.session.protocol.load import load_protocol, williams_orders
from study.session.query_policy import (
    POPULATION_COARSE_RATE,
    POPULATION_ERROR_RATE,
    BayesSource,
    InformationGainPolicy,
    answer_model,
    entropy,
    episode_measures,
    expected_gain,
    kappa_visibility,
    session_policy,
)
from study.tasks.fetch_tool import TOOLS, FetchTool
from study.tasks.table_assembly import BIN_CLASSES, TableAssembly

ROOT = Path(__file__).resolve().parents[1]


# ---- light stand-ins for a task and a step (no MuJoCo) ------------------------------------------
# The task classes without their MuJoCo worlds: what the policies read is declared on the class.
FETCH = FetchTool.__new__(FetchTool)
TABLE = TableAssembly.__new__(TableAssembly)


@dataclass
class FakeTruth:
    robot_belief: np.ndarray
    visible: dict
    state: dict = field(default_factory=dict)


@dataclass
class FakeStep:
    t: int
    truth: FakeTruth
    message: str = "nothing"


def step(belief, visible: bool, t: int = 0) -> FakeStep:
    return FakeStep(t, FakeTruth(np.asarray(belief, float), {"human": visible}))


def model(task: FetchTool | TableAssembly, query: str, e: float = 0.0, c: float = 0.0):
    pol = InformationGainPolicy(task, BayesSource(), 0.0, e, c)
    lik, blind = pol.models[query]
    return lik, blind


UNIFORM6 = np.full(6, 1 / 6)


# ---- the formula, by hand -----------------------------------------------------------------------
def test_noise_free_gains_are_the_entropy_of_the_answer_partition():
    lik, blind = model(FETCH, "which")
    assert expected_gain(UNIFORM6, lik, 1.0, blind) == pytest.approx(math.log(6))
    lik, blind = model(FETCH, "colour")  # brown 2, white 2, red 1, blue 1 of 6 tools
    assert expected_gain(UNIFORM6, lik, 1.0, blind) == pytest.approx(2 / 3 * math.log(3) + 1 / 3 * math.log(6))
    lik, blind = model(FETCH, "type")  # three types of two tools each
    assert expected_gain(UNIFORM6, lik, 1.0, blind) == pytest.approx(math.log(3))


def test_visibility_scales_a_noise_free_gain_and_blind_answers_tell_nothing():
    lik, blind = model(FETCH, "which")
    # seen with probability v the answer pins the tool, else it is "nothing": I = v H(K)
    assert expected_gain(UNIFORM6, lik, 0.5, blind) == pytest.approx(0.5 * math.log(6))
    assert expected_gain(UNIFORM6, lik, 0.0, blind) == pytest.approx(0.0)
    assert FETCH.vocab.options["which"][blind] == "nothing"
    lik, blind = model(TABLE, "where")
    assert TABLE.vocab.options["where"][blind] == "cannot_see"


def test_a_settled_belief_gains_nothing_and_two_bins_gain_log2():
    lik, blind = model(TABLE, "where")
    one = np.eye(7)[BIN_CLASSES.index("aligned")]
    assert expected_gain(one, lik, 1.0, blind) == pytest.approx(0.0)
    two = np.zeros(7)
    two[[BIN_CLASSES.index("aligned"), BIN_CLASSES.index("right_small")]] = 0.5
    assert expected_gain(two, lik, 1.0, blind) == pytest.approx(math.log(2))


def test_error_rate_gain_matches_a_hand_computed_mutual_information():
    # red vs blue machine, 50/50; e = 0.3: the honest colour with 0.7, each other colour 0.1
    lik, blind = model(FETCH, "colour", e=0.3)
    b = np.zeros(6)
    b[[TOOLS.index("red_machine"), TOOLS.index("blue_machine")]] = 0.5
    h_a = -(2 * 0.4 * math.log(0.4) + 2 * 0.1 * math.log(0.1))
    h_a_given_k = -(0.7 * math.log(0.7) + 3 * 0.1 * math.log(0.1))
    assert expected_gain(b, lik, 1.0, blind) == pytest.approx(h_a - h_a_given_k)


def test_coarse_answers_to_which_split_between_type_and_colour():
    lik, _ = model(FETCH, "which", e=0.0, c=0.2)
    opts = list(FETCH.vocab.options["which"])
    k = TOOLS.index("white_table")
    assert lik[k, opts.index("tool:white_table")] == pytest.approx(0.8)
    assert lik[k, opts.index("type:table")] == pytest.approx(0.1)
    assert lik[k, opts.index("colour:white")] == pytest.approx(0.1)
    np.testing.assert_allclose(lik.sum(1), 1.0)


def test_entropy_in_nats():
    assert entropy(UNIFORM6) == pytest.approx(math.log(6))
    assert entropy(np.array([1.0, 0.0])) == 0.0


@pytest.mark.parametrize(("task", "query", "honest"), [
    (FETCH, "which", "tool:brown_table"), (FETCH, "colour", "colour:red"), (TABLE, "where", "right_large"),
])
def test_answer_model_matches_the_scripted_participants(task, query, honest):
    """The robot's likelihood is what the scripted participants do (Monte Carlo, 6000 answers)."""
    e, c = 0.2, 0.3
    options, lik = answer_model(task.vocab, query, [honest], e, c)
    person = ScriptedParticipant("X", ScriptedParams(seed=3, error_rate=e, coarse_rate=c))
    counts = dict.fromkeys(options, 0)
    n = 6000
    for i in range(n):
        prompt = QueryPrompt(task.name, i, 1, query, "?", task.vocab.answer_options(query), honest)
        counts[person.answer(prompt).symbol] += 1
    freq = np.array([counts[o] / n for o in options])
    np.testing.assert_allclose(freq, lik[0], atol=0.02)


def test_population_rates_are_the_scripted_participants_defaults():
    sig = inspect.signature(ScriptedParams.individual).parameters
    assert sig["error_rate"].default == POPULATION_ERROR_RATE
    assert sig["coarse_rate"].default == POPULATION_COARSE_RATE


# ---- visibility from the model's own views ------------------------------------------------------
def test_kappa_visibility():
    w = np.array([0, 1, 2, 3, 4, 5] * 4)
    assert kappa_visibility(w, w, 6) == pytest.approx(1.0)  # every view shows its particle's tool
    assert kappa_visibility(w, np.zeros_like(w), 6) == pytest.approx(0.0)  # one label whatever the world
    rng = np.random.default_rng(0)
    assert kappa_visibility(w, rng.permutation(w), 6) < 0.3  # unrelated labels: near chance
    assert kappa_visibility(np.zeros(8, int), np.zeros(8, int), 6) == 1.0  # settled: raw agreement
    with pytest.raises(ValueError):
        kappa_visibility(w, w[:3], 6)


# ---- the policies' choices ----------------------------------------------------------------------
def test_fetch_policy_asks_which_when_seen_and_fetches_when_not():
    pol = InformationGainPolicy(FETCH, BayesSource(), query_cost=0.2)
    assert pol.act(step(UNIFORM6, True)) == ("idle", "which")
    assert pol.last_decision.gains["which"] > pol.last_decision.gains["colour"] > pol.last_decision.gains["type"]
    pol.reset()
    assert pol.act(step(UNIFORM6, False)) == (f"fetch:{TOOLS[0]}", "none")  # nothing to learn: act
    assert pol.act(step(UNIFORM6, True, t=1)) == ("idle", "none")  # committed: idles
    pol.reset()
    assert pol.act(step(np.eye(6)[4], True)) == ("fetch:red_machine", "none")
    pol.reset()
    assert pol.act(step(UNIFORM6, True, t=FETCH.T - 2)) == (f"fetch:{TOOLS[0]}", "none")  # last decision


def test_fetch_policy_cost_decides():
    b = np.zeros(6)
    b[[TOOLS.index("red_machine"), TOOLS.index("blue_machine")]] = 0.5
    cheap, dear = (InformationGainPolicy(FETCH, BayesSource(), query_cost=c) for c in (0.1, 0.8))
    assert cheap.act(step(b, True))[1] in ("which", "colour")  # each tells ~log 2 = 0.69 nats
    assert dear.act(step(b, True)) == ("fetch:red_machine", "none")


def test_table_policy_moves_pushes_and_asks():
    pol = InformationGainPolicy(TABLE, BayesSource(), query_cost=0.2)
    assert pol.act(step(np.eye(7)[BIN_CLASSES.index("right_medium")], True)) == ("table_right", "none")
    assert pol.act(step(np.eye(7)[BIN_CLASSES.index("left_small")], True)) == ("table_left", "none")
    spread = np.array([3, 2, 1, 1, 1, 2, 3]) / 13
    assert pol.act(step(spread, True)) == ("idle", "where")
    assert pol.act(step(spread, False)) == ("idle", "none")  # cannot learn, cannot tell the side
    assert pol.act(step(np.eye(7)[BIN_CLASSES.index("aligned")], True)) == ("push_down", "none")
    assert pol.act(step(spread, True)) == ("idle", "none")  # pushed: idles


def test_episode_measures_by_hand():
    ex = [(None, None, "nothing"), ("colour", "idle", "nothing"), ("which", "idle", "tool:red_machine"),
          ("none", "fetch:red_machine", "nothing"), ("none", "idle", "nothing"), ("none", "idle", "nothing")]
    m = episode_measures(FetchTool, ex, {"fetched": "red_machine", "instruction": "red_machine"})
    assert m == {"queries_asked": 2.0, "useless_queries": 1.0, "steps_to_act": 3.0, "correct_action": 1.0}
    ex = [(None, None, "nothing")] + [("where", "idle", "cannot_see")] * 9
    m = episode_measures(TableAssembly, ex, {"assembled": False})
    assert m == {"queries_asked": 9.0, "useless_queries": 9.0, "steps_to_act": 10.0, "correct_action": 0.0}


# ---- with the simulator (MuJoCo, no models) -----------------------------------------------------
@pytest.mark.parametrize(("task_name", "pose"), [("fetch_tool", "far"), ("table_assembly", "high")])
def test_bayes_policy_asks_no_useless_query_where_the_scripted_one_does(task_name, pose):
    from study.session.dialogue import dialogue_steps
    from study.tasks import make_task

    task = make_task(task_name)
    try:
        person = ScriptedParticipant("X", ScriptedParams(seed=1))
        useless = {}
        for name, opts in (("scripted", {}), ("bayes", {"policy": "information_gain", "belief": "bayes"})):
            pol = session_policy(task, opts)
            steps = list(dialogue_steps(task, pol, person, 0, 5, options=task.human_poses[pose]))
            assert not steps[0].step.truth.visible["human"]
            ex = [(d.query, d.action, d.step.message) for d in steps]
            useless[name] = episode_measures(task, ex, steps[-1].step.truth.state)["useless_queries"]
        assert useless == {"scripted": task.T - 1, "bayes": 0.0}
    finally:
        task.close()


def test_bayes_policy_fetches_the_right_tool_in_two_steps_at_the_near_seat():
    from study.session.dialogue import dialogue_steps
    from study.tasks import make_task

    task = make_task("fetch_tool")
    try:
        pol = session_policy(task, {"policy": "information_gain", "belief": "bayes", "query_cost": 0.2})
        person = ScriptedParticipant("X", ScriptedParams(seed=1))  # error- and coarse-free
        steps = list(dialogue_steps(task, pol, person, 0, 7, options={"human_seat": "near"}))
        assert [d.query for d in steps[1:3]] == ["which", "none"]
        assert steps[2].action.startswith("fetch:")
        assert steps[-1].step.truth.state["fetched"] == steps[-1].step.truth.state["instruction"]
    finally:
        task.close()


# ---- the protocol -------------------------------------------------------------------------------
def test_williams_design_is_balanced():
    rows = williams_orders(3)
    assert len(rows) == 6
    for pos in range(3):
        assert sorted(r[pos] for r in rows) == [0, 0, 1, 1, 2, 2]
    pairs = [(r[i], r[i + 1]) for r in rows for i in range(2)]
    # every ordered pair of conditions follows one another equally often (first-order carry-over)
    assert sorted(pairs) == sorted([(a, b) for a in range(3) for b in range(3) if a != b] * 2)
    assert len(williams_orders(4)) == 4


def test_active_protocol():
    p = load_protocol(ROOT / "protocols" / "active.toml")
    assert p.query_design and [c.id for c in p.conditions] == ["scripted", "ig_leapt_t", "ig_bayes"]
    assert len(p.participants) == 12 and all(s.kind == "scripted" for s in p.participants)
    assert p.conditions[0].options["fetch_tool"] == {"order": ["colour", "type"], "policy": "scripted"}
    assert p.conditions[1].options["table_assembly"] == {"query_cost": 0.2, "policy": "information_gain",
                                                         "belief": "leapt_transformer"}
    orders = {tuple(c.id for c in p.condition_order(i)) for i in range(12)}
    assert len(orders) == 6
    plan = p.episode_plan(0, "fetch_tool")
    assert [e.episode for e in plan] == list(range(6)) and [e.pose for e in plan[:2]] == ["near", "far"]
    assert [e.seed for e in plan[:2]] == [e.seed for e in plan[2:4]]  # matched across conditions
    assert p.episode_plan(1, "table_assembly")[0].pose == "high"


def test_existing_protocols_are_unchanged():
    from study.results import DIALOGUE_FIELDS, SESSION_FIELDS, session_fields

    for name in ("pilot", "smoke"):
        p = load_protocol(ROOT / "protocols" / f"{name}.toml")
        assert not p.query_design and session_fields(p.query_design) == SESSION_FIELDS + DIALOGUE_FIELDS
        for i, spec in enumerate(p.participants):
            plan = p.episode_plan(i, "fetch_tool")
            assert [(e.episode, e.prompt_episode, e.seed, e.pose) for e in plan] == \
                [(e, e, s, None) for e, s in enumerate(p.episode_seeds(spec))]
            assert plan[0].condition.options == p.robot


# ---- one tiny session end to end ----------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny_models(ckpt) -> Path:
    """The session's tiny models of both tasks, with the ego classifiers the policies read."""
    return ckpt


def test_tiny_active_session(tiny_models, tmp_path):
    from study.recording.verify import read_entities
    from study.session.runner import run_study

    text = (ROOT / "protocols" / "active.toml").read_text()
    text = text.replace("episodes_per_task = 2 ", "episodes_per_task = 1 ").replace("particles = 32", "particles = 8")
    text = text.replace('methods = ["leapt_transformer", "leapt_gru", "baseline_s", "baseline_d"]',
                        'methods = ["leapt_transformer", "leapt_gru"]')
    text = text.split('\n[[participants]]\nid = "P03"')[0]
    proto = tmp_path / "active_tiny.toml"
    proto.write_text(text)
    out = run_study(proto, tmp_path / "out", checkpoints=tiny_models)
    df = pd.read_csv(out / "results.csv")
    assert list(df.columns)[-2:] == ["condition", "human_pose"]
    robot = df[df.method == "robot"]
    # 2 participants x 2 tasks x 3 conditions x 1 episode, 4 measures each
    assert len(robot) == 2 * 2 * 3 * 4
    assert set(robot.measure) == {"queries_asked", "useless_queries", "steps_to_act", "correct_action"}
    assert set(df[df.measure == "final_robot_belief_kl"].method) == {"leapt_transformer", "leapt_gru"}
    p1 = df[(df.participant == "P01") & (df.task == "fetch_tool")]
    assert set(p1.human_pose) == {"near"} and set(df[df.participant == "P02"].human_pose) == {"far", "high"}
    far = robot[(robot.human_pose == "far") & (robot.measure == "useless_queries")].set_index("condition").value
    assert far["scripted"] == 4 and far["ig_bayes"] == 0
    manifest = json.loads((out / "session.json").read_text())
    assert [c["id"] for c in manifest["conditions"]] == ["scripted", "ig_leapt_t", "ig_bayes"]
    assert manifest["design"][1]["condition_order"] == ["ig_leapt_t", "ig_bayes", "scripted"]
    assert manifest["design"][1]["human_poses"]["fetch_tool"] == ["far"] * 3
    from study.manifest import SessionManifest

    read = SessionManifest.read(out / "session.json")  # the design's entries round-trip beside the fields
    assert read.query_design and read.to_dict() == manifest and list(read.to_dict()) == list(manifest)
    report = (out / "report.md").read_text()
    assert "## Query policies" in report and "Table-Assembly: targets" in report
    entities = read_entities(out / "P01.rrd")
    assert any(e.endswith("fetch_tool/robot/query_gain") for e in entities)
