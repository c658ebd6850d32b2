"""The training loop: it learns, batches are whole episodes, and it resumes where it stopped."""

from dataclasses import replace

import numpy as np
import pytest
import torch
from synthetic import TINY, make_dataset, tiny_preset

from leapt.data import EpisodeBatches, split_episodes
from leapt.models import ModelConfig
from leapt.presets import TrainPreset
from leapt.train import _NoBar, learning_rate, read_checkpoint, train
from study.tasks import model_config, train_preset


@pytest.fixture(autouse=True)
def _threads():
    torch.set_num_threads(1)


class _StopAfter(_NoBar):
    """A progress bar that interrupts training after `steps` optimiser steps (Ctrl-C mid-run)."""

    def __init__(self, steps: int):
        self.left = steps

    def __call__(self, total, desc):
        return self

    def update(self, n):
        self.left -= n
        if self.left < 0:
            raise KeyboardInterrupt


def test_overfits_tiny_dataset(tmp_path):
    """LEAPT-GRU on 4 episodes: the reconstruction error (x + y) falls by at least 4x in 150 steps.
    (The total loss includes the entropy bonus and can go negative, so it is not the measure.)"""
    ds = make_dataset(episodes=4, T=3, size=32, seed=0)
    idx = np.arange(4)
    out = train("leapt_gru", ds, idx, idx[:1], TINY, tiny_preset(150, ckpt_every=150), tmp_path / "m.pt", seed=0)
    first = train("leapt_gru", ds, idx, idx[:1], TINY, tiny_preset(1), tmp_path / "first.pt", seed=0)
    def rec(h):
        return h["train"]["rec_x"] + h["train"]["rec_y"]

    start, end = rec(first["history"][0]), rec(out["history"][-1])
    assert end < start / 4, f"loss {start:.1f} -> {end:.1f}"
    assert out["finished"] and out["step"] == 150


def test_resume_continues_identically(tmp_path):
    ds = make_dataset(episodes=4, T=3, size=32, seed=0)
    tr, va = split_episodes(4, 0.25, seed=0)
    full = tmp_path / "full.pt"
    part = tmp_path / "part.pt"
    train("baseline_s", ds, tr, va, TINY, tiny_preset(4), full, seed=1)
    train("baseline_s", ds, tr, va, TINY, tiny_preset(4), part, seed=1, epochs=2)
    # an interrupted run: the checkpoint says 2 of 4 epochs; fake that by relabelling the run length
    ck = torch.load(part, weights_only=True)
    ck["epochs"], ck["finished"] = 4, False
    torch.save(ck, part)
    out = train("baseline_s", ds, tr, va, TINY, tiny_preset(4), part, seed=1)
    assert out["epoch"] == 4 and len(out["history"]) == 4
    a, b = read_checkpoint(full)["state_dict"], read_checkpoint(part)["state_dict"]
    for k in a:
        torch.testing.assert_close(a[k], b[k], msg=k)


@pytest.mark.parametrize("schedule", ["constant", "cosine"])
def test_interrupted_run_resumes_to_the_same_weights(tmp_path, schedule):
    """Ctrl-C after 2 of 4 epochs, then the same command again: the weights equal an uninterrupted
    run's (the cosine rate is computed from the step, so the resumed run continues its curve)."""
    ds = make_dataset(episodes=4, T=3, size=32, seed=0)
    tr, va = split_episodes(4, 0.25, seed=0)  # 3 training episodes: one step per epoch
    preset = tiny_preset(4, lr_schedule=schedule)
    full, part = tmp_path / "full.pt", tmp_path / "part.pt"
    train("baseline_s", ds, tr, va, TINY, preset, full, seed=1)
    with pytest.raises(KeyboardInterrupt):
        train("baseline_s", ds, tr, va, TINY, preset, part, seed=1, progress=_StopAfter(2))
    assert read_checkpoint(part)["epoch"] == 2 and not read_checkpoint(part)["finished"]
    out = train("baseline_s", ds, tr, va, TINY, preset, part, seed=1)
    assert out["epoch"] == 4 and out["finished"]
    a, b = read_checkpoint(full)["state_dict"], read_checkpoint(part)["state_dict"]
    for k in a:
        torch.testing.assert_close(a[k], b[k], msg=k)


def test_cosine_rate_falls_from_lr_to_zero_and_constant_stays():
    cos, const = tiny_preset(4, lr=1e-3, lr_schedule="cosine"), tiny_preset(4, lr=1e-3)
    rates = [learning_rate(cos, step, 100) for step in range(101)]
    assert rates[0] == pytest.approx(1e-3) and rates[50] == pytest.approx(5e-4) and rates[100] == pytest.approx(0.0)
    assert all(a > b for a, b in zip(rates, rates[1:], strict=False))
    assert {learning_rate(const, step, 100) for step in range(101)} == {1e-3}
    with pytest.raises(ValueError, match="lr_schedule 'step'.*constant, cosine"):
        learning_rate(tiny_preset(4, lr_schedule="step"), 0, 100)


def test_a_cosine_run_trains_other_weights_than_a_constant_one(tmp_path):
    """The schedule is used (and recorded): the same seed and data give other weights."""
    ds = make_dataset(episodes=4, T=3, size=32, seed=0)
    runs = {}
    for schedule in ("constant", "cosine"):
        out = train("baseline_d", ds, np.arange(3), np.arange(3, 4), TINY, tiny_preset(3, lr_schedule=schedule),
                    tmp_path / f"{schedule}.pt", seed=0)
        runs[schedule] = read_checkpoint(tmp_path / f"{schedule}.pt")["state_dict"]
        assert out["preset"].get("lr_schedule", "constant") == schedule
    assert any(not torch.equal(runs["constant"][k], runs["cosine"][k]) for k in runs["constant"])


def test_finished_run_is_not_retrained(tmp_path):
    ds = make_dataset(episodes=4, T=3, size=32, seed=0)
    p = tmp_path / "d.pt"
    first = train("baseline_d", ds, np.arange(3), np.arange(3, 4), TINY, tiny_preset(1), p)
    written = p.stat().st_mtime_ns
    again = train("baseline_d", ds, np.arange(3), np.arange(3, 4), TINY, tiny_preset(1), p)
    # skipped, not retrained: a retrain would give the same checksum, but would rewrite the file
    assert again.get("skipped") is True and not first.get("skipped")
    assert p.stat().st_mtime_ns == written
    assert first["content_checksum"] == again["content_checksum"]
    other = train("baseline_d", ds, np.arange(3), np.arange(3, 4), TINY, tiny_preset(2), p)  # other settings: retrained
    assert not other.get("skipped") and p.stat().st_mtime_ns != written


def test_batches_are_whole_episodes():
    ds = make_dataset(episodes=7, T=3, size=32, seed=0)
    ds.arrays["robot_pose"][:] = np.arange(7, dtype=np.float32)[:, None, None]  # episode id in every step
    batches = EpisodeBatches(ds, np.arange(7), batch_size=3, seed=0)
    seen = []
    for b in batches.epoch():
        pose = b["robot_pose"][..., 0]
        assert pose.shape[1] == 3
        assert bool((pose == pose[:, :1]).all())  # one episode per row, never crossing boundaries
        seen += pose[:, 0].int().tolist()
    assert sorted(seen) == list(range(7))
    assert "human_image" not in b and "label_tool" not in b  # evaluation-only roles never batched


def test_split_holds_out_episodes():
    tr, va = split_episodes(10, 0.1, seed=0)
    assert len(va) == 1 and len(tr) == 9 and not set(tr) & set(va)


def test_every_task_declares_both_presets_at_its_own_episode_length():
    """A task's presets are its own declaration (study.tasks): both exist, name themselves, match
    the task's episode length, and its model settings are fields of ModelConfig."""
    from leapt.presets import PRESETS
    from study.tasks import task_class, task_names

    for name in task_names():
        cls = task_class(name)
        assert set(cls.presets) == set(PRESETS), name
        for preset in PRESETS:
            got = train_preset(name, preset)
            assert got.name == preset and got.T == cls.T and got.episodes > 0 and got.epochs > 0, (name, preset)
        assert model_config(name) == ModelConfig(**cls.model_settings)
    with pytest.raises(ValueError, match="preset"):
        train_preset("fetch_tool", "huge")
    with pytest.raises(ValueError, match="unknown task"):
        train_preset("no_such_task", "pilot")


def test_reseed_rule_retrains_a_collapsed_leapt_codebook_and_records_every_attempt(tmp_path, monkeypatch):
    """A LEAPT model whose codebook leaves a class without a code is retrained from seed + 1000,
    at most twice; baselines are never re-seeded; every attempt lands in attempts.json."""
    import json

    from synthetic import make_dataset

    from leapt.dataset_io import save_dataset
    from study.trained import training

    ds = make_dataset(episodes=6, T=3, size=32, seed=0)
    ds.manifest["task"] = "fetch_tool"
    save_dataset(ds, tmp_path / "data")
    seeds: list[tuple[str, int]] = []

    def fake_train(method, ds, tr, va, cfg, preset, path, seed, resume, epochs, progress):
        seeds.append((method, seed))
        return {"step": 1, "history": []}

    verdicts = iter([["white_table"], ["white_table"], ["white_table"]])
    monkeypatch.setattr(training, "train", fake_train)
    monkeypatch.setattr(training, "_classes_without_code",
                        lambda task, m, ds, out, clf: next(verdicts) if m.startswith("leapt") else [])
    training.train_task_models("fetch_tool", ["leapt_gru", "baseline_s"], "pilot", tmp_path / "data", tmp_path / "ck")
    assert seeds == [("leapt_gru", 0), ("leapt_gru", 1000), ("leapt_gru", 2000), ("baseline_s", 0)]
    attempts = json.loads((tmp_path / "ck" / "attempts.json").read_text())
    assert [a["seed"] for a in attempts if a["method"] == "leapt_gru"] == [0, 1000, 2000]
    assert attempts[-1] == {"method": "baseline_s", "seed": 0, "classes_without_code": []}


#: a one-epoch preset over 5 training episodes, batch 2 (method_batch varies per test)
BATCH_PRESET = TrainPreset("test", 6, 3, epochs=1, pt_epochs=1, batch_size=2, lr=1e-3, bf16=False)


def _one_epoch(method: str, preset: TrainPreset, path) -> dict:
    """One epoch of `method` on 5 training episodes of a small synthetic set (1 held out)."""
    ds = make_dataset(episodes=6, T=3, size=32, seed=0)
    return train(method, ds, np.arange(5), np.arange(5, 6), TINY, preset, path, seed=0)


def test_d_chi_trains_with_its_own_batch_and_records_it(tmp_path):
    """d_chi's batch in method_batch: its checkpoint counts steps and records settings by it,
    while a world model of the same preset keeps batch_size."""
    preset = replace(BATCH_PRESET, method_batch=(("perspective", 4),))
    world = _one_epoch("baseline_d", preset, tmp_path / "w.pt")
    dchi = _one_epoch("perspective", preset, tmp_path / "p.pt")
    assert (world["step"], world["preset"]["batch_size"]) == (3, 2)  # ceil(5 / 2)
    assert (dchi["step"], dchi["preset"]["batch_size"]) == (2, 4)  # ceil(5 / 4)
    assert "pt_batch_size" not in dchi["preset"]


def test_a_world_model_named_in_method_batch_trains_with_that_batch(tmp_path):
    """method_batch overrides batch_size for the models it names only, and the run settings record
    the batch used, not the table (other models' checkpoints are not invalidated by it)."""
    preset = replace(BATCH_PRESET, method_batch=(("baseline_d", 5),))
    named = _one_epoch("baseline_d", preset, tmp_path / "d.pt")
    other = _one_epoch("baseline_s", preset, tmp_path / "s.pt")
    assert (named["step"], named["preset"]["batch_size"]) == (1, 5)  # ceil(5 / 5)
    assert (other["step"], other["preset"]["batch_size"]) == (3, 2)  # ceil(5 / 2)
    assert "method_batch" not in other["preset"]
    assert other["preset"] == _one_epoch("baseline_s", BATCH_PRESET, tmp_path / "s2.pt")["preset"]
    with pytest.raises(ValueError, match="method_batch names \\['leapt_gruu'\\]"):
        replace(BATCH_PRESET, method_batch=(("leapt_gruu", 8),))
