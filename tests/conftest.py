"""Shared test set-up: offscreen rendering and one thread, so numbers repeat on any CPU."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402


@pytest.fixture(scope="session", autouse=True)
def _single_thread():
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a dependency
        return
    torch.set_num_threads(1)


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    """Tiny trained models of both study tasks in a training folder (tests/session_env.py), built
    once per test module that asks for them."""
    from session_env import build_env

    return build_env(tmp_path_factory.mktemp("env"))
