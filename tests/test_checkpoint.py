"""Checkpoints: round trip gives identical samples; bad files fail with one clear sentence."""

import numpy as np
import pytest
import torch
from synthetic import make_dataset

from leapt.data import check_specs
from leapt.dataset_io import DatasetError
from leapt.live import LiveBelief
from leapt.models import ModelConfig
from leapt.presets import TrainPreset
from leapt.spec import ModalitySpec
from leapt.train import CheckpointError, load_checkpoint, read_checkpoint, train

TINY = ModelConfig(channels=(8, 8, 16, 16), embed=32, hidden=32, s_dim=6, h_classes=8, heads=2, layers=1, max_len=8)
PRESET = TrainPreset("test", 4, 3, epochs=1, pt_epochs=1, batch_size=4, lr=1e-3, ckpt_every=1, bf16=False)


@pytest.fixture(autouse=True)
def _threads():
    torch.set_num_threads(1)


@pytest.fixture(scope="module")
def ds():
    d = make_dataset(episodes=4, T=3, size=32, seed=0)
    d.manifest["task"] = "fetch_tool"
    return d


@pytest.fixture(scope="module")
def ckpts(ds, tmp_path_factory):
    root = tmp_path_factory.mktemp("ck")
    idx = np.arange(4)
    for m in ("leapt_transformer", "baseline_s", "perspective"):
        train(m, ds, idx[:3], idx[3:], TINY, PRESET, root / f"{m}.pt")
    return root


def _samples(model, pt, ds, seed):
    live = LiveBelief(model, pt, n=6, seed=seed)
    for t in range(3):
        live.observe({k: v[1, t] for k, v in ds.arrays.items()})
    return live.sample_world()["world_image"], live.predict_human_belief()["world_image"]


@pytest.mark.parametrize("method", ["leapt_transformer", "baseline_s"])
def test_round_trip_gives_identical_samples(ds, ckpts, method, tmp_path):
    model, ck = load_checkpoint(ckpts / f"{method}.pt", task="fetch_tool", method=method)
    pt, _ = load_checkpoint(ckpts / "perspective.pt", method="perspective")
    assert ck["dataset_checksum"] and ck["code_version"].startswith("0.1.0") and ck["config"] == TINY.to_dict()
    a = _samples(model, pt, ds, seed=7)
    # save the loaded model again, reload, compare under the same seed
    from leapt.train import save_checkpoint

    meta = {k: v for k, v in ck.items() if k not in ("state_dict", "optimizer", "content_checksum")}
    save_checkpoint(tmp_path / "again.pt", model, meta)
    model2, _ = load_checkpoint(tmp_path / "again.pt", task="fetch_tool", method=method)
    b = _samples(model2, pt, ds, seed=7)
    for x, y in zip(a, b, strict=True):
        assert torch.equal(x, y)
    c = _samples(model2, pt, ds, seed=8)
    if method == "leapt_transformer":  # a different seed draws different particles
        assert not torch.equal(a[0], c[0])


def test_wrong_task_or_method(ckpts):
    p = ckpts / "baseline_s.pt"
    with pytest.raises(CheckpointError, match=r"baseline_s\.pt.*task 'fetch_tool', not 'table_assembly'"):
        read_checkpoint(p, task="table_assembly")
    with pytest.raises(CheckpointError, match=r"method 'baseline_s', not 'leapt_gru'"):
        load_checkpoint(p, method="leapt_gru")


def test_wrong_version(ckpts, tmp_path):
    ck = torch.load(ckpts / "baseline_s.pt", weights_only=True)
    ck["leapt_version"] = "0.0.1"
    torch.save(ck, tmp_path / "old.pt")
    with pytest.raises(CheckpointError, match=r"old\.pt: made by leapt '0\.0\.1'"):
        read_checkpoint(tmp_path / "old.pt")


def test_truncated_and_missing(ckpts, tmp_path):
    raw = (ckpts / "baseline_s.pt").read_bytes()
    (tmp_path / "cut.pt").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(CheckpointError, match=r"cut\.pt: truncated or corrupt"):
        read_checkpoint(tmp_path / "cut.pt")
    with pytest.raises(CheckpointError, match="no such checkpoint"):
        read_checkpoint(tmp_path / "nope.pt")


def test_altered_weights(ckpts, tmp_path):
    ck = torch.load(ckpts / "baseline_s.pt", weights_only=True)
    k = next(iter(ck["state_dict"]))
    ck["state_dict"][k] = ck["state_dict"][k] + 1
    torch.save(ck, tmp_path / "edit.pt")
    with pytest.raises(CheckpointError, match="content checksum"):
        read_checkpoint(tmp_path / "edit.pt")


def test_dataset_modalities_mismatch(ds):
    other = [s if s.name != "message" else ModalitySpec("message", "vector", (9,), "message") for s in ds.specs]
    with pytest.raises(DatasetError, match=r"data/x: modality 'message'"):
        check_specs(ds, other, "data/x")
    fewer = [s for s in ds.specs if s.name != "prev_action"]
    with pytest.raises(DatasetError, match=r"missing \['prev_action'\]|extra \['prev_action'\]"):
        check_specs(ds, fewer, "data/x")


def test_checkpoint_for_other_modalities(ckpts, ds):
    other = [s if s.name != "message" else ModalitySpec("message", "vector", (9,), "message") for s in ds.specs]
    with pytest.raises(CheckpointError, match=r"baseline_s\.pt: trained on other modalities.*'message'"):
        load_checkpoint(ckpts / "baseline_s.pt", specs=other)
    load_checkpoint(ckpts / "baseline_s.pt", specs=ds.specs)  # the same modalities load fine
