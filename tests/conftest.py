"""Shared test set-up: offscreen rendering and one thread, so numbers repeat on any CPU; the tiny
trained study environment, built once per test session."""

import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402

SMOKE = Path(__file__).resolve().parents[1] / "protocols" / "smoke.toml"


@pytest.fixture(scope="session", autouse=True)
def _single_thread():
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a dependency
        return
    torch.set_num_threads(1)


@pytest.fixture(scope="session")
def ckpt(tmp_path_factory):
    """Tiny trained models and both classifiers of both study tasks in a training folder
    (tests/session_env.py), built once per test session: read it, never change it (copy it first,
    as the tests that damage models do)."""
    from session_env import build_env

    return build_env(tmp_path_factory.mktemp("env"))


@pytest.fixture(scope="session")
def exported(ckpt) -> dict:
    """The Fetch-Tool models of `ckpt` exported in the shipped format: {"root", "ckpt", "models"}
    (`root/data/fetch_tool` is the dataset the export read). Read-only, as `ckpt` is."""
    from tiny_models import export_tiny

    return export_tiny(ckpt.parent, "fetch_tool")


@pytest.fixture(scope="session")
def smoke_session(ckpt, tmp_path_factory):
    """protocols/smoke.toml run once on `ckpt` in this process (`--jobs 1 --no-report`): the
    uninterrupted reference that resumed, Ray-run or damaged sessions are held to. Read-only: copy
    it before damaging it."""
    from study.cli import main

    out = tmp_path_factory.mktemp("smoke_session") / "smoke"
    assert main(["run", str(SMOKE), "--out", str(out), "--models", str(ckpt), "--jobs", "1", "--no-report"]) == 0
    return out
