"""A Ctrl-C or SIGTERM that lands while a renderer makes or frees its GL context is held until the
context is whole or gone: a half-freed context is destroyed again by its finalizer at exit, which
printed an EGL_BAD_CONTEXT traceback after a clean stop (seen in CI)."""

from __future__ import annotations

import signal

import mujoco
import pytest
from mujoco import gl_context

from study.tasks import render

MODEL = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='0.1'/></worldbody></mujoco>")


def test_a_signal_inside_the_block_is_delivered_once_after_it():
    seen: list[str] = []
    previous = signal.signal(signal.SIGTERM, lambda signum, frame: seen.append("handler"))
    try:
        with render.signals_held():
            signal.raise_signal(signal.SIGTERM)
            seen.append("block finished")
        assert seen == ["block finished", "handler"]
        assert signal.getsignal(signal.SIGTERM) is not None and len(seen) == 2
    finally:
        signal.signal(signal.SIGTERM, previous)


def test_ctrl_c_during_close_still_frees_the_gl_context():
    renderer = render.BatchRenderer(MODEL, 32, 32)
    gl = renderer._gl
    real_free = gl.free

    def interrupted_free() -> None:
        signal.raise_signal(signal.SIGINT)  # lands before the context is destroyed
        real_free()

    gl.free = interrupted_free
    # Python's own Ctrl-C handler, whatever this process inherited (a shell that starts a job in
    # the background without job control makes it ignore SIGINT, and Python keeps that)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            renderer.close()
    finally:
        signal.signal(signal.SIGINT, previous)
        del gl.free  # the finalizer calls free() again
    assert gl._context is None and renderer._gl is None
    renderer.close()  # a second close is a no-op


def test_a_failure_while_making_the_renderer_frees_its_gl_context(monkeypatch):
    made: list[gl_context.GLContext] = []

    class Recorded(gl_context.GLContext):
        def __init__(self, *args) -> None:
            super().__init__(*args)
            made.append(self)

    def broken_context(*args) -> None:
        raise RuntimeError("no GL resources")

    monkeypatch.setattr(render.gl_context, "GLContext", Recorded)
    monkeypatch.setattr(render.mujoco, "MjrContext", broken_context)
    with pytest.raises(RuntimeError, match="no GL resources"):
        render.BatchRenderer(MODEL, 32, 32)
    assert len(made) == 1 and made[0]._context is None
