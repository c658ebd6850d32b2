"""bf16 autocast only where the CPU computes bf16 natively (emulated it ran 3.4x slower than fp32
here), overridable by LEAPT_BF16; a session names its choice in session.json and keeps it when it
resumes, so that the rows it wrote before an interruption reproduce."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from leapt.nets import native_bf16
from study.session.folder import prepare
from study.session.protocol.load import load_protocol

SMOKE = Path(__file__).resolve().parents[1] / "protocols" / "smoke.toml"


@pytest.mark.parametrize("forced, want", [("0", False), ("1", True)])
def test_leapt_bf16_decides(monkeypatch, forced, want):
    monkeypatch.setenv("LEAPT_BF16", forced)
    assert native_bf16() is want


def test_without_the_variable_the_cpu_decides(monkeypatch):
    monkeypatch.delenv("LEAPT_BF16", raising=False)
    has = torch.cpu._is_amx_tile_supported() or torch.cpu._is_avx512_bf16_supported()
    assert native_bf16() is bool(has)


def test_a_resumed_session_keeps_the_autocast_it_started_with(ckpt, tmp_path, monkeypatch):
    protocol, out = load_protocol(SMOKE), tmp_path / "smoke"
    monkeypatch.setenv("LEAPT_BF16", "0")
    assert prepare(protocol, out, checkpoints=ckpt) is False
    assert json.loads((out / "session.json").read_text())["autocast"] == "fp32"
    monkeypatch.setenv("LEAPT_BF16", "1")  # resumed on a CPU that has bf16
    assert prepare(protocol, out, checkpoints=ckpt) is False
    assert prepare(protocol, out, fresh=True, checkpoints=ckpt) is True
    assert json.loads((out / "session.json").read_text())["autocast"] == "bf16"


@pytest.mark.parametrize("forced", ["0", "1"])
def test_training_autocasts_only_where_the_cpu_allows_and_records_it(tmp_path, monkeypatch, forced):
    from dataclasses import replace

    import numpy as np
    from synthetic import TINY, make_dataset, tiny_preset

    from leapt.train import read_checkpoint, train

    monkeypatch.setenv("LEAPT_BF16", forced)
    calls: list[bool] = []
    real = torch.autocast

    def spy(device_type, *args, enabled=True, **kwargs):
        calls.append(bool(enabled))
        return real(device_type, *args, enabled=enabled, **kwargs)

    monkeypatch.setattr(torch, "autocast", spy)
    ds = make_dataset(episodes=2, T=3, size=32, seed=0)
    train("baseline_d", ds, np.arange(2), np.arange(1), TINY, replace(tiny_preset(1), bf16=True), tmp_path / "d.pt", seed=0)
    assert calls and set(calls) == {forced == "1"}
    assert read_checkpoint(tmp_path / "d.pt")["preset"]["bf16"] is (forced == "1")
