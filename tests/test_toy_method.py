"""Adding a method takes one module and one registry line: a fifth, toy method (tests/toy_method.py)
is named, coloured, built, trained, run live, scored by the evaluation and held to the targets
with nothing else edited."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd
import protocol_env
import pytest
import torch
from synthetic import TINY, make_dataset, tiny_preset
from toy_method import ENTRY, NAME, ToyFilter

from leapt import config, methods
from leapt.live import LiveBelief
from leapt.models import build_model
from leapt.perspective import PerspectiveModel
from leapt.train import load_checkpoint, train
from study.commands import train as train_command  # imported before the toy method is registered
from study.evaluation.episode import LIMIT

TOY_TASK = "toy_ball"
PAPER = ("leapt_transformer", "leapt_gru", "baseline_s", "baseline_d")


@pytest.fixture(autouse=True)
def _threads():
    torch.set_num_threads(1)


@pytest.fixture
def registered(monkeypatch):
    """The toy method's one registry line."""
    monkeypatch.setitem(methods.REGISTRY, NAME, ENTRY)


def test_the_registry_line_is_all_that_names_colours_and_builds_it(registered):
    from study import names
    from study.evaluation import figures, run
    from study.session.protocol import load as protocol
    from study.session.protocol import schema as protocol_schema
    from study.trained import shipped

    # every list of methods, wherever it was imported from and whenever, now holds it
    for listed in (config.METHODS, names.METHODS, protocol.METHODS, protocol_schema.METHODS, run.METHODS):
        assert tuple(listed) == (*PAPER, NAME)
    assert NAME in shipped.WORLD_NAMES and NAME in methods.CONTENDERS and NAME not in methods.BASELINES
    shown = [names.display(m) for m in names.METHODS]
    colours = [names.rgb(m) for m in names.METHODS]
    assert names.display(NAME) == figures.LABELS[NAME] == "Toy-Fifth" and len(set(shown)) == 5
    assert names.METHOD_RGB[NAME] == (86, 180, 233) and figures.COLOURS[NAME] == "#56b4e9" and len(set(colours)) == 5
    # the paper's four keep their colours (Okabe-Ito)
    assert [names.METHOD_RGB[m] for m in PAPER] == [(230, 159, 0), (204, 121, 167), (0, 114, 178), (0, 158, 115)]
    ds = make_dataset(episodes=2, T=2, size=32, seed=0)
    model = build_model(NAME, ds.specs, TINY)
    assert isinstance(model, ToyFilter) and model.method == NAME
    # it reads the shared settings only: LEAPT's and Baseline-S's leave its trained models current
    want = TINY.to_dict()
    assert config.config_diff(NAME, {**want, "h_classes": 4, "y_drop": 0.1}, want) == []
    assert config.config_diff(NAME, {**want, "s_dim": 4}, want) == ["s_dim"]


def test_the_registry_is_gone_with_the_line():
    from study import names

    assert NAME not in config.METHODS and names.display(NAME) == NAME
    with pytest.raises(ValueError, match="unknown method 'toy_fifth'"):
        build_model(NAME, make_dataset(episodes=1, T=1, size=32).specs, TINY)


def test_the_toy_method_trains_and_runs_live(registered, tmp_path):
    ds = make_dataset(episodes=4, T=3, size=32, seed=0)
    out = train(NAME, ds, np.arange(3), np.arange(3, 4), TINY, tiny_preset(3), tmp_path / f"{NAME}.pt", seed=0)
    assert out["step"] == 3 and np.isfinite(out["history"][-1]["val"]["loss"])
    model, ck = load_checkpoint(tmp_path / f"{NAME}.pt", task="synthetic", method=NAME, specs=ds.specs)
    assert isinstance(model, ToyFilter) and ck["method"] == NAME

    def episode(seed: int) -> tuple[dict, dict]:
        live = LiveBelief(model, PerspectiveModel(ds.specs, TINY), n=4, seed=seed)
        for t in range(3):
            robot = live.observe({s.name: ds.arrays[s.name][0, t] for s in ds.specs})
        return robot, live.predict_human_belief()

    robot, human = episode(seed=1)
    assert robot["z"].shape == (4, TINY.s_dim) and human["world_image"].shape == (4, 32, 32, 3)
    again, _ = episode(seed=1)
    torch.testing.assert_close(robot["z"], again["z"])  # its own random stream: the same seed, the same particles
    assert not torch.allclose(robot["z"], episode(seed=2)[0]["z"])


class _FirstClass:
    """A stand-in classifier: every image is class 0."""

    def predict(self, images: np.ndarray) -> np.ndarray:
        return np.zeros(len(images), dtype=np.int64)


@pytest.fixture
def toy_task(monkeypatch):
    from study.tasks import REGISTRY

    monkeypatch.setitem(REGISTRY, TOY_TASK, "toy_task:ToyBall")


def test_the_evaluation_scores_the_toy_method(registered, toy_task):
    from study.evaluation.episode import evaluate_episode
    from study.evaluation.plans import episode_plan
    from study.evaluation.targets import target_figures
    from study.tasks import make_task

    task, scratch = make_task(TOY_TASK), make_task(TOY_TASK)
    try:
        specs = task.modality_specs()
        live = LiveBelief(build_model(NAME, specs, TINY), PerspectiveModel(specs, TINY), n=4, **task.stream_rules())
        out = evaluate_episode(task, scratch, episode_plan(TOY_TASK, 0, seed=0), 0, {NAME: live},
                               {"world": _FirstClass(), "ego": _FirstClass()}, n=4, seed=0)
    finally:
        task.close()
        scratch.close()
    df = pd.DataFrame(out.rows)
    mine = df[df.method == NAME]
    assert {"robot_belief_kl", "belief_pt_kl"} <= set(mine.measure) and set(mine.step) == {0, 1, 2}
    assert np.isfinite(mine.value).all()
    assert f"{TOY_TASK}/gap/{NAME}" in target_figures(df)  # a contender: its belief-PT gap is a target


def _belief_pt(values: dict[str, list[float]], limit: list[float]) -> pd.DataFrame:
    return pd.DataFrame([{"task": "fetch_tool", "condition": "c", "method": m, "episode": 0, "step": t,
                          "measure": "belief_pt_kl", "value": v}
                         for m, vals in {**values, LIMIT: limit}.items() for t, v in enumerate(vals)])


#: belief-PT KL per step: the toy method is the best of all at every step; without it, Baseline-S
#: beats both LEAPT models at step 1
ROWS = {"leapt_transformer": [0.3, 0.9, 0.9], "leapt_gru": [0.4, 0.8, 1.5], "baseline_s": [1.0, 0.5, 1.2],
        "baseline_d": [2.0, 2.0, 2.0], NAME: [0.2, 0.1, 0.2]}


def test_wins_is_the_better_contender_below_every_baseline_as_the_registry_says(registered, monkeypatch):
    from study.evaluation.targets import target_figures, target_of, target_rows

    limit = [0.02, 0.02, 0.02]
    f = target_figures(_belief_pt(ROWS, limit))
    assert f["fetch_tool/wins"] == pytest.approx(1.0)  # the better contender is the toy one, below every baseline
    assert f["fetch_tool/gap/toy_fifth"] == pytest.approx(0.5 / 3 - 0.02)
    # every registered method must be in the rows for a wins figure
    assert "fetch_tool/wins" not in target_figures(_belief_pt({m: ROWS[m] for m in PAPER}, limit))
    # the same line with baseline=True: the toy method is now a baseline every contender must beat
    monkeypatch.setitem(methods.REGISTRY, NAME, replace(ENTRY, baseline=True))
    f = target_figures(_belief_pt(ROWS, limit))
    assert f["fetch_tool/wins"] == pytest.approx(0.0) and "fetch_tool/gap/toy_fifth" not in f
    assert f["fetch_tool/gap/leapt_gru"] == pytest.approx(2.7 / 3 - 0.02)
    assert target_of(f"false_belief/fb/switched/{NAME}").upper  # held below 0.6, as a baseline
    row = next(r for r in target_rows([_belief_pt(ROWS, limit)], draws=50) if r.key == "fetch_tool/wins")
    assert row.mean == pytest.approx(0.0)  # the bootstrap's terms read the registry too


def test_the_reseed_rule_and_the_codebook_check_read_the_registry(registered, monkeypatch):
    from study.trained import training

    assert not training.has_codebook(NAME) and training.has_codebook("leapt_gru")
    assert not training.has_codebook("perspective")
    monkeypatch.setitem(methods.REGISTRY, NAME, replace(ENTRY, codebook=True))
    assert training.has_codebook(NAME)


# ---- through the commands: evaluate, a study session, train ---------------------------------------
@pytest.fixture(scope="module")
def cli_registered():
    """The toy method's registry line, and the toy task's (module scope: the models train once)."""
    from study.tasks import REGISTRY

    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(methods.REGISTRY, NAME, ENTRY)
        mp.setitem(REGISTRY, TOY_TASK, "toy_task:ToyBall")
        yield


@pytest.fixture(scope="module")
def toy_models(cli_registered, tmp_path_factory):
    """The toy method, Baseline-D and d_chi on the toy task, trained briefly by the real pipeline."""
    from study.collect import collect_dataset
    from study.instrument.classifiers import TrainConfig, checkpoint_path, train_classifier
    from study.trained.training import train_task_models

    root = tmp_path_factory.mktemp("toy_method")
    ckpt = root / "checkpoints"
    collect_dataset(TOY_TASK, episodes=6, seed=3, out_dir=root / "data" / TOY_TASK, progress=False)
    train_task_models(TOY_TASK, [NAME, "baseline_d", "perspective"], "pilot", root / "data" / TOY_TASK,
                      ckpt / TOY_TASK, seed=0, epochs=1, resume=False, collect_if_missing=False)
    for view in ("world", "ego"):
        clf = train_classifier(TOY_TASK, view, seed=0, config=TrainConfig(n_train_per_class=12, n_test_per_class=4, epochs=2))
        clf.save(checkpoint_path(TOY_TASK, view, ckpt / "classifiers"))
    return root


def test_leapt_study_evaluate_takes_the_toy_method(toy_models, tmp_path):
    from study.cli import main

    out = tmp_path / "eval"
    assert main(["evaluate", "--task", TOY_TASK, "--methods", NAME, "--episodes", "2", "--particles", "4",
                 "--models", str(toy_models / "checkpoints"), "--out", str(out), "--no-progress"]) == 0
    df = pd.read_csv(out / "results.csv")
    assert NAME in set(df.method) and "baseline_d" not in set(df.method)
    assert np.isfinite(df[(df.method == NAME) & df.measure.str.endswith("_kl")].value).all()
    assert f"{TOY_TASK}/gap/{NAME}" in (out / "summary.md").read_text()


def test_a_study_session_runs_the_toy_method(toy_models, tmp_path):
    from study.cli import main

    protocol = tmp_path / "toy.toml"
    protocol.write_text(protocol_env.toy("toy_method", TOY_TASK, [NAME, "baseline_d"], episodes=1, particles=4))
    out = tmp_path / "study"
    assert main(["run", str(protocol), "--out", str(out), "--models", str(toy_models / "checkpoints"), "--jobs", "1"]) == 0
    df = pd.read_csv(out / "results.csv")
    assert set(df.method) >= {NAME, "baseline_d"}
    assert "Toy-Fifth" in (out / "report.md").read_text()


def test_leapt_study_train_takes_the_toy_method(toy_models, tmp_path):
    from study.cli import main

    assert NAME in train_command.METHOD_CHOICES  # a live view of the registry
    out = tmp_path / "ck"
    assert main(["train", "--task", TOY_TASK, "--method", NAME, "--data", str(toy_models / "data" / TOY_TASK),
                 "--out", str(out), "--epochs", "1", "--classifiers", str(toy_models / "checkpoints" / "classifiers")]) == 0
    assert (out / f"{NAME}.pt").exists() and NAME in (out / "checks.json").read_text()
