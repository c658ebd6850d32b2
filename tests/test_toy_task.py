"""Adding a task takes one module and one registry line: a fourth, toy task (tests/toy_task.py)
is collected, trained, given its classifiers, run in a study session and evaluated through
`leapt-study` (`study.cli.main`) with nothing else edited."""

from __future__ import annotations

import pandas as pd
import protocol_env
import pytest

from study.cli import main
from study.recording.verify import read_entities, verify_recording

TOY = "toy_ball"
METHODS = ["leapt_transformer", "leapt_gru", "baseline_s", "baseline_d"]
PROTOCOL = protocol_env.toy("toy", TOY, METHODS, episodes=2, particles=8)


@pytest.fixture(scope="module")
def registered():
    """The toy task's one registry line (module scope: the models are trained once)."""
    from study.tasks import REGISTRY

    REGISTRY[TOY] = "toy_task:ToyBall"
    yield
    del REGISTRY[TOY]


@pytest.fixture(scope="module")
def toy_models(registered, tmp_path_factory):
    """The toy task's data, models and classifiers made by the commands a user runs (`collect`,
    `train`, `classifiers train`), briefly: the toy's preset trains for one epoch and its classifier
    settings are tiny."""
    root = tmp_path_factory.mktemp("toy")
    ckpt, data = root / "checkpoints", root / "data" / TOY
    assert main(["collect", "--task", TOY, "--episodes", "6", "--seed", "3", "--out", str(data)]) == 0
    # trained before its classifiers, as in a first run: the LEAPT re-seed rule and the check table
    # are then off (said as warnings), so each model is trained once
    assert main(["train", "--task", TOY, "--data", str(data), "--out", str(ckpt / TOY), "--seed", "0",
                 "--epochs", "1"]) == 0
    assert main(["classifiers", "train", "--task", TOY, "--out", str(ckpt / "classifiers"), "--quiet"]) == 0
    return ckpt


def test_the_commands_made_the_toy_tasks_models(toy_models, capsys):
    from study.trained.store import load_classifier

    assert sorted(p.name for p in (toy_models / TOY).glob("*.pt")) == sorted(f"{m}.pt" for m in [*METHODS, "perspective"])
    for view in ("world", "ego"):
        clf = load_classifier(TOY, view, toy_models)
        assert clf.task == TOY and clf.classes == ["red", "blue"] and clf.accuracy >= 0.99
    capsys.readouterr()
    # the commands list the tasks when they are called: a refusal names the toy task among them
    assert main(["classifiers", "train", "--task", "toy_bal"]) == 2
    assert f"use one of fetch_tool, table_assembly, false_belief, {TOY} or all" in capsys.readouterr().err


def test_the_toy_task_is_a_study_task_by_its_own_declaration(registered):
    from study import names
    from study.tasks import study_task_names, train_preset

    assert TOY in study_task_names() and names.display(TOY) == "Toy-Ball"
    assert train_preset(TOY, "pilot").T == 3


def test_a_study_session_runs_on_the_toy_task(toy_models, tmp_path):
    protocol = tmp_path / "toy.toml"
    protocol.write_text(PROTOCOL)
    out = tmp_path / "study"
    assert main(["run", str(protocol), "--out", str(out), "--models", str(toy_models), "--jobs", "1"]) == 0
    df = pd.read_csv(out / "results.csv")
    assert set(df.task) == {TOY} and set(df.method) == set(METHODS) and set(df.participant) == {"T01", "T02"}
    per = df.groupby(["participant", "method", "episode", "measure"]).size()
    assert set(per) == {3}  # T = 3 steps of every measure
    # the scripted robot asks at the reset step; a participant at the front seat answers the colour
    asked = df[(df.step == 1) & (df.measure == "robot_belief_kl")]
    assert set(asked["query"]) == {"colour"} and set(asked.answer) <= {"red", "blue"}
    for pid in ("T01", "T02"):
        verify_recording(out / f"{pid}.rrd")
        entities = read_entities(out / f"{pid}.rrd")
        assert len(entities[f"/{TOY}/cameras/world"]) == 2 * 3
        assert all(len(entities[f"/{TOY}/methods/{m}/human_belief"]) == 2 * 3 for m in METHODS)
    assert "Toy-Ball" in (out / "report.md").read_text()


def test_an_evaluation_runs_on_the_toy_task(toy_models, tmp_path):
    out = tmp_path / "eval"
    assert main(["evaluate", "--task", TOY, "--episodes", "2", "--particles", "8", "--models", str(toy_models),
                 "--out", str(out), "--no-progress"]) == 0
    df = pd.read_csv(out / "results.csv")
    assert set(df.task) == {TOY} and set(df.episode) == {0, 1} and set(df.step) == {0, 1, 2}
    assert set(METHODS) <= set(df.method)
    limit = df[(df.method == "bayes_limit") & (df.measure == "belief_pt_kl")]
    assert len(limit) == 2 * 3 and (limit.value >= 0).all()
