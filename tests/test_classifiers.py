"""The evaluation classifiers and the reference methods that verify the measuring chain.

Budget: small render sets and few epochs (the checkpointed instrument uses
`TrainConfig()`; these use a fraction of it and must still pass the SPEC's 99%).
"""

import numpy as np
import pytest
from oracle import _counts, scenario_truth, score_reference

from study.cli import main
from study.evaluation import metrics
from study.instrument import classifiers as C
from study.tasks.fetch_tool import TOOLS

SMALL = C.TrainConfig(n_train_per_class=60, n_test_per_class=30, epochs=8)


@pytest.fixture(scope="module")
def fetch_world() -> C.Classifier:
    return C.train_classifier("fetch_tool", "world", seed=3, config=SMALL)


def test_fetch_tool_world_reaches_99_percent(fetch_world):
    assert fetch_world.n_test == 30 * len(TOOLS)
    assert fetch_world.accuracy >= C.TARGET_ACCURACY


def test_false_belief_ego_reaches_99_percent():
    clf = C.train_classifier("false_belief", "ego", seed=1,
                             config=C.TrainConfig(n_train_per_class=80, n_test_per_class=40, epochs=8, batch=32))
    assert clf.classes == ["left", "right"]
    assert clf.accuracy >= C.TARGET_ACCURACY


def test_render_set_is_balanced_seeded_and_ego_sees_the_hidden_thing():
    x1, y1 = C.render_set("table_assembly", "ego", 2, seed=5)
    x2, y2 = C.render_set("table_assembly", "ego", 2, seed=5)
    assert x1.shape == (14, 64, 64, 3) and x1.dtype == np.uint8
    np.testing.assert_array_equal(np.bincount(y1), [2] * 7)
    np.testing.assert_array_equal(x1, x2)
    np.testing.assert_array_equal(y1, y2)
    x3, _ = C.render_set("table_assembly", "ego", 2, seed=6)
    assert not np.array_equal(x1, x3)


def test_unknown_task_or_view():
    with pytest.raises(ValueError, match="unknown view"):
        C.checkpoint_path("fetch_tool", "top")
    with pytest.raises(ValueError, match="unknown task"):
        C.render_set("nope", "world", 1, 0)


def test_save_load_roundtrip_and_checksum(fetch_world, tmp_path):
    path = fetch_world.save(tmp_path / "fetch_tool_world.pt")
    back = C.Classifier.load(path)
    assert back.classes == list(TOOLS) and back.accuracy == fetch_world.accuracy
    x, _ = C.render_set("fetch_tool", "world", 1, seed=9)
    np.testing.assert_array_equal(back.predict(x), fetch_world.predict(x))
    # float images in [0, 1] (what decoders emit) classify the same as uint8
    np.testing.assert_array_equal(back.predict(x.astype(np.float32) / 255.0), back.predict(x))

    import torch

    ck = torch.load(path, weights_only=True)
    name = next(iter(ck["state_dict"]))
    ck["state_dict"][name] = ck["state_dict"][name] + 1.0
    torch.save(ck, path)
    with pytest.raises(ValueError, match="checksum"):
        C.Classifier.load(path)


def test_a_save_that_fails_leaves_the_old_checkpoint_whole(fetch_world, tmp_path, monkeypatch):
    import errno
    import os

    from study import outputs
    from study.errors import UserError

    path = fetch_world.save(tmp_path / "fetch_tool_world.pt")
    before = path.read_bytes()

    def full_disk(src, dst):
        raise OSError(errno.ENOSPC, "No space left on device", str(dst))

    monkeypatch.setattr(outputs.os, "replace", full_disk)
    with pytest.raises(UserError, match="fetch_tool_world.pt"):
        fetch_world.save(path)
    monkeypatch.setattr(outputs.os, "replace", os.replace)
    assert path.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == [path.name]


def test_load_or_train_uses_intact_checkpoint_and_retrains_corrupt_one(fetch_world, tmp_path, monkeypatch):
    fetch_world.save(C.checkpoint_path("fetch_tool", "world", tmp_path))
    monkeypatch.setattr(C, "train_classifier", lambda *a, **k: pytest.fail("retrained an intact checkpoint"))
    assert C.load_or_train_classifier("fetch_tool", "world", root=tmp_path).accuracy == fetch_world.accuracy

    C.checkpoint_path("fetch_tool", "world", tmp_path).write_bytes(b"not a checkpoint")
    calls = []
    monkeypatch.setattr(C, "train_classifier", lambda *a, **k: calls.append(a) or fetch_world)
    assert C.load_or_train_classifier("fetch_tool", "world", root=tmp_path) is fetch_world
    assert calls == [("fetch_tool", "world")]
    assert C.Classifier.load(C.checkpoint_path("fetch_tool", "world", tmp_path)).classes == list(TOOLS)


# ---- the reference methods through the whole chain --------------------------------------------
BROWN = np.array([0.5, 0, 0.5, 0, 0, 0])


def test_scenario_truths_come_from_the_task():
    np.testing.assert_allclose(scenario_truth("fetch_tool:start"), np.full(6, 1 / 6))
    np.testing.assert_allclose(scenario_truth("fetch_tool:colour_brown"), BROWN)
    np.testing.assert_allclose(scenario_truth("fetch_tool:brown_table"), np.eye(6)[2])


def test_oracle_scores_about_zero(fetch_world):
    # Sampling noise alone: 2N·KL → χ²_1 for two candidates, E[KL] = 1/(2N) = 0.005 and
    # P(KL > 0.05) = P(χ²_1 > 10) ≈ 0.002; the ε smoothing adds nothing when p̂'s support is p's.
    truth = scenario_truth("fetch_tool:colour_brown")
    score = score_reference("oracle", "fetch_tool", truth, fetch_world, n=100, seed=0)
    assert score.instrument_accuracy >= 0.99
    assert score.consistent_share == 1.0
    assert score.distinct == 2
    assert score.kl < 0.05
    assert score.kl == pytest.approx(score.kl_intended, abs=0.03)  # ≤ 1 misread sample's cost


def test_uniform_scores_the_kl_of_the_uniform_distribution(fetch_world):
    # Stratified with N = 120 = 20·6, the intended histogram is exactly uniform, so the score must
    # be KL(s_ε(u) ‖ s_ε(p)) = 3.05 nats against "colour = brown"; each misread sample would move it
    # by ~0.05, so the tolerance allows none.
    truth = scenario_truth("fetch_tool:colour_brown")
    known = metrics.kl(metrics.smooth(np.full(6, 1 / 6)), truth)
    assert known == pytest.approx(3.05, abs=0.005)
    score = score_reference("uniform", "fetch_tool", truth, fetch_world, n=120, seed=1, stratified=True)
    assert score.kl_intended == pytest.approx(known, abs=1e-12)
    assert score.kl == pytest.approx(known, abs=0.02)
    assert score.consistent_share == pytest.approx(1 / 3, abs=0.01)


def test_stratified_counts_are_the_rounded_truth():
    np.testing.assert_array_equal(_counts(np.full(6, 1 / 6), 100), [17, 17, 17, 17, 16, 16])
    np.testing.assert_array_equal(_counts(BROWN, 100), [50, 0, 50, 0, 0, 0])


# ---- the CLI ------------------------------------------------------------------------------------
def test_cli_rejects_unknown_task(capsys):
    assert main(["classifiers", "train", "--task", "nope"]) == 2
    assert "is not a task" in capsys.readouterr().err


def test_cli_trains_saves_and_prints_accuracy(fetch_world, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(C, "train_classifier", lambda task, view, **k: fetch_world)  # skip the real training
    assert main(["classifiers", "train", "--task", "fetch_tool", "--out", str(tmp_path), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "held-out acc" in out and out.count("fetch_tool") >= 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fetch_tool_ego.pt", "fetch_tool_world.pt"]
