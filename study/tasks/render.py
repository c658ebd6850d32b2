"""Batched offscreen rendering: several cameras side by side in one framebuffer, one read-back.

Reading pixels back from the GL driver dominates the cost of a small frame, so a task step draws
its three 64x64 RGB views (and its two 128x128 segmentation views) into one buffer each and reads
them back once, instead of once per camera.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

import mujoco
import numpy as np
from mujoco import gl_context

_GEOM = int(mujoco.mjtObj.mjOBJ_GEOM)


@contextmanager
def signals_held() -> Iterator[None]:
    """Hold Ctrl-C (SIGINT) and SIGTERM until the block ends, then deliver them.

    An interrupt that lands inside `GLContext.free` after the EGL context is destroyed, or inside
    `__init__` before the renderer owns it, leaves a context that its finalizer destroys again at
    exit, which prints an EGL_BAD_CONTEXT traceback after a clean stop. Off the main thread
    (where Python runs no signal handlers) the block runs as is.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        if signal.getsignal(sig) is not None:  # None: a handler not set from Python; leave it
            previous[sig] = signal.signal(sig, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        for sig in caught:
            signal.raise_signal(sig)  # now under the handler the block held it from


class BatchRenderer:
    """RGB and segmentation renders of named cameras, one row of viewports per call."""

    def __init__(self, model: mujoco.MjModel, width: int, height: int, max_geom: int = 2000) -> None:
        self.model = model
        self.width, self.height = width, height
        self._gl: gl_context.GLContext | None = None
        self._ctx: mujoco.MjrContext | None = None
        with signals_held():
            self._gl = gl_context.GLContext(width, height)
            try:
                self._gl.make_current()
                self._ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
                mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._ctx)
            except BaseException:
                self.close()
                raise
        self._scene = mujoco.MjvScene(model, maxgeom=max_geom)
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._pert = mujoco.MjvPerturb()

    def _draw(self, data: mujoco.MjData, camera: str, option: mujoco.MjvOption) -> None:
        self._camera.fixedcamid = self.model.camera(camera).id
        mujoco.mjv_updateScene(self.model, data, option, self._pert, self._camera,
                               mujoco.mjtCatBit.mjCAT_ALL.value, self._scene)

    def rgb(self, data: mujoco.MjData, cameras: list[tuple[str, mujoco.MjvOption]], size: int) -> list[np.ndarray]:
        """One uint8 HxWx3 frame per (camera, option), each `size` x `size`."""
        self._gl.make_current()
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = False
        self._scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = False
        for i, (cam, opt) in enumerate(cameras):
            rect = mujoco.MjrRect(i * size, 0, size, size)
            self._draw(data, cam, opt)
            mujoco.mjr_render(rect, self._scene, self._ctx)
        n = len(cameras)
        buf = np.empty((size, n * size, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(buf, None, mujoco.MjrRect(0, 0, n * size, size), self._ctx)
        buf = buf[::-1]  # GL rows run bottom-up
        return [np.ascontiguousarray(buf[:, i * size:(i + 1) * size]) for i in range(n)]

    def segmentation(self, data: mujoco.MjData, cameras: list[tuple[str, mujoco.MjvOption]],
                     size: int) -> list[np.ndarray]:
        """One int32 HxW map of geom ids (-1: background or not a geom) per camera."""
        self._gl.make_current()
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = True
        self._scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = True
        lookups = []
        for i, (cam, opt) in enumerate(cameras):
            rect = mujoco.MjrRect(i * size, 0, size, size)
            self._draw(data, cam, opt)
            mujoco.mjr_render(rect, self._scene, self._ctx)
            # segid -> geom id for this camera's scene (the geom list differs per camera option)
            lut = np.full(self._scene.ngeom + 2, -1, dtype=np.int32)
            for g in self._scene.geoms[: self._scene.ngeom]:
                if g.segid != -1 and g.objtype == _GEOM:
                    lut[g.segid + 1] = g.objid
            lookups.append(lut)
        n = len(cameras)
        buf = np.empty((size, n * size, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(buf, None, mujoco.MjrRect(0, 0, n * size, size), self._ctx)
        buf = buf[::-1].astype(np.int32)
        seg = buf[..., 0] + (buf[..., 1] << 8) + (buf[..., 2] << 16)
        out = []
        for i, lut in enumerate(lookups):
            ids = seg[:, i * size:(i + 1) * size]
            out.append(lut[np.clip(ids, 0, len(lut) - 1)])
        return out

    def close(self) -> None:
        """Free the GL resources (idempotent); an interrupt during it is delivered afterwards."""
        with signals_held():
            if self._gl is None:
                return
            self._gl.make_current()
            if self._ctx is not None:
                self._ctx.free()
                self._ctx = None
            self._gl.free()
            self._gl = None
