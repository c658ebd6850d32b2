"""The evaluation chain of `study/evaluation/run.py` on reference "methods" with the LiveBelief interface.

The fakes draw classes (stratified, N = 120, so every histogram the truths allow is exact) and emit
images whose first pixel is the class; a fake classifier reads it back. An oracle that samples the
robot's exact belief (and a simulated human who believes what the sampled view shows) must score
KL = 0 on every measure whose target is the robot-information truth; a uniform sampler must score
exactly KL(s_ε(u) ‖ s_ε(p)). The real tasks supply the steps and the hypothesis replays.
"""

from __future__ import annotations

import csv

import numpy as np
import pytest
from oracle import _counts

from study.evaluation import metrics
from study.evaluation.plans import episode_plan, run_world
from study.evaluation.run import FIELDS, EvalConfig, evaluate
from study.evaluation.truths import conditional_targets, hypothesis_truths, targets
from study.tasks import make_task

N = 120  # 120 · p is an integer for p in {1/6, 1/2, 1}


class FakeMethod:
    """Samples label classes; images carry the class in their pixels (LiveBelief's interface)."""

    def __init__(self, mode: str, k: int, n: int = N) -> None:
        self.mode, self.k, self.n = mode, k, n
        self.reset(0)

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)
        self.human: dict = {"t": 0}

    def observe(self, step: dict, human: dict | None = None) -> dict:
        p = np.asarray(step["robot_belief"], float) if self.mode == "oracle" else np.full(self.k, 1.0 / self.k)
        self.classes = self.rng.permutation(np.repeat(np.arange(self.k), _counts(p / p.sum(), self.n)))
        z = np.eye(self.k)[self.classes] + 0.05 * self.rng.standard_normal((self.n, self.k))
        self.human = {"t": self.human["t"] + 1, "particles": {"h": z.astype(np.float32)}}
        return {}

    def _img(self, classes: np.ndarray, n: int | None) -> np.ndarray:
        k = self.n if n is None else n
        return np.broadcast_to(classes[:k, None, None, None].astype(np.uint8), (k, 64, 64, 3)).copy()

    def sample_world(self, n: int | None = None) -> dict:
        return {"world_image": self._img(self.classes, n)}

    def predict_human_view(self, pose, n: int | None = None) -> dict:
        return {"robot_image": self._img(self.classes, n)}

    def predict_human_belief(self, n: int | None = None) -> dict:
        return {"world_image": self._img(self.classes, n)}  # the human believes what its view shows


class PixelClassifier:
    def predict(self, images: np.ndarray) -> np.ndarray:
        return np.asarray(images)[:, 0, 0, 0].astype(int)


def _factories(modes=("oracle", "uniform")):
    def methods(task_name, task):
        return {m: FakeMethod(m, len(task.label_classes)) for m in modes}

    def classifiers(task_name):
        return {"world": PixelClassifier(), "ego": PixelClassifier()}

    return methods, classifiers


@pytest.fixture(scope="module")
def fetch_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval")
    cfg = EvalConfig(tasks=("fetch_tool",), methods=("oracle", "uniform"), episodes=6, particles=N, seed=3,
                     out=out, progress=False)
    return cfg, evaluate(cfg, *_factories())


def _values(rows, method, measure):
    return {(r["episode"], r["step"]): r["value"] for r in rows if r["method"] == method and r["measure"] == measure}


def test_oracle_scores_zero_and_uniform_the_known_kl(fetch_run):
    _, res = fetch_run
    rows = res["rows"]
    for measure in ("robot_belief_kl", "visual_pt_kl", "belief_pt_kl", "belief_pt_cond_kl"):
        vals = _values(rows, "oracle", measure)
        assert len(vals) == 6 * 5  # one whole block: the six tools
        assert max(vals.values()) < 1e-9, (measure, vals)
    # the literal target (the human has seen the screen: one-hot) is out of reach of the robot's
    # information; the oracle scores exactly the limit the evaluation reports for it
    lim = _values(rows, "bayes_limit", "belief_pt_true_kl")
    got = _values(rows, "oracle", "belief_pt_true_kl")
    assert got.keys() == lim.keys() and all(abs(got[k] - lim[k]) < 1e-9 for k in got)
    assert all(lim[(ep, 0)] > 1.0 and lim[(ep, 3)] == pytest.approx(0.0, abs=1e-12) for ep in range(6))  # t=3: colour + type pin it
    # uniform: KL(s(u) ‖ s(p)) exactly, in the episode whose tool is the brown cabinet
    u = np.full(6, 1 / 6)
    e = next(r["episode"] for r in rows if r["hidden"] == "brown_cabinet")
    ep0 = {(0, t): v for (ep, t), v in _values(rows, "uniform", "robot_belief_kl").items() if ep == e}
    brown = np.array([0.5, 0, 0.5, 0, 0, 0])
    assert ep0[(0, 0)] == pytest.approx(0.0, abs=1e-12)  # nothing known: uniform is exact
    assert ep0[(0, 2)] == pytest.approx(metrics.kl(metrics.smooth(u), brown), abs=1e-9)  # 3.05 nats
    assert ep0[(0, 3)] == pytest.approx(metrics.kl(metrics.smooth(u), np.eye(6)[0]), abs=1e-9)
    assert metrics.kl(metrics.smooth(u), brown) == pytest.approx(3.05, abs=0.01)
    # diagnostics beside the KL
    assert _values(rows, "uniform", "robot_belief_distinct")[(e, 2)] == 6
    assert _values(rows, "uniform", "robot_belief_consistent")[(e, 2)] == pytest.approx(2 / 6)
    assert _values(rows, "oracle", "robot_belief_consistent")[(e, 2)] == 1.0


def test_writer_outputs_and_seeded(fetch_run, tmp_path):
    cfg, res = fetch_run
    with open(res["csv"], newline="") as f:
        reader = csv.DictReader(f)
        assert tuple(reader.fieldnames) == FIELDS
        table = list(reader)
    assert len(table) == len(res["rows"]) and {r["task"] for r in table} == {"fetch_tool"}
    names = {p.name for p in res["figures"]}
    assert names == {"results_kl.png", "results_pca.png", "results_samples.png"}
    for p in res["figures"]:
        assert p.stat().st_size > 1000
    assert "robot_belief_kl" in (cfg.out / "summary.md").read_text()
    again = evaluate(EvalConfig(**{**cfg.__dict__, "out": tmp_path}), *_factories())
    assert (tmp_path / "results.csv").read_bytes() == res["csv"].read_bytes()
    assert again["meta"]["seed"] == 3


def test_false_belief_targets_follow_the_switch():
    task, scratch = make_task("false_belief"), make_task("false_belief")
    try:
        plans = [episode_plan("false_belief", e, seed=0) for e in range(8)]
        for switched in (False, True):
            plan = next(p for p in plans if p.condition == ("switched" if switched else "not_switched"))
            records = run_world(task, plan)
            hyps = hypothesis_truths(scratch, plan, records)
            last, hyp = records[-1].step.truth, hyps[-1]
            np.testing.assert_allclose(targets(hyp, 2)["belief_pt"], [0.5, 0.5])  # the robot cannot tell
            cond = conditional_targets(hyp, 2)
            for r in (0, 1):  # given the drill at r now, the human believes r, or the old side if swapped
                np.testing.assert_allclose(cond[r], np.eye(2)[1 - r if switched else r])
            # the real human's belief is the conditional truth of the real drill side
            np.testing.assert_allclose(cond[last.label], last.human_belief)
    finally:
        task.close()
        scratch.close()


def test_table_assembly_condition_lets_the_human_see():
    task, scratch = make_task("table_assembly"), make_task("table_assembly")
    try:
        plan = episode_plan("table_assembly", 0, seed=0)
        records = run_world(task, plan)
        assert all(r.step.truth.visible["human"] for r in records)
        assert records[0].query == "where"
        hyps = hypothesis_truths(scratch, plan, records)
        for rec, hyp in zip(records, hyps, strict=True):
            # the human sees: what the view shows and what the human believes are the robot's belief
            np.testing.assert_allclose(targets(hyp, 7)["visual_pt"], rec.step.truth.robot_belief, atol=1e-12)
            np.testing.assert_allclose(targets(hyp, 7)["belief_pt"], rec.step.truth.robot_belief, atol=1e-12)
    finally:
        task.close()
        scratch.close()



def test_every_task_plan_walks_whole_blocks_in_a_seeded_order():
    """Any whole number of blocks holds every hidden state equally often, for every registered task
    (the toy task included), and the order within a block changes with the seed."""
    from collections import Counter

    from study.evaluation.plans import block_size, whole_blocks
    from study.tasks import REGISTRY, task_names

    REGISTRY["toy_ball"] = "toy_task:ToyBall"
    try:
        assert "toy_ball" in task_names()
        for name in task_names():
            n = block_size(name)
            assert n >= 2 and whole_blocks(name, 1) == n and whole_blocks(name, n + 1) == 2 * n
            for seed in (0, 1):
                plans = [episode_plan(name, e, seed) for e in range(3 * n)]
                cells = Counter((p.condition, p.hidden) for p in plans)
                assert len(cells) == n and set(cells.values()) == {3}, (name, seed, cells)
                for b in range(3):  # each block on its own is balanced, too
                    assert len({(p.condition, p.hidden) for p in plans[b * n:(b + 1) * n]}) == n
            orders = {tuple(episode_plan(name, e, seed).hidden for e in range(n)) for seed in range(6)}
            assert len(orders) > 1, name  # seeded, not a fixed cycle
    finally:
        del REGISTRY["toy_ball"]
