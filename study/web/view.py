"""The human seat's view rendered large for a person: the same MuJoCo camera the models see at
the task's size (64 x 64), drawn again at a size a person can read. The models never see it."""

from __future__ import annotations

import copy

import numpy as np

from participants.base import QueryPrompt
from participants.keyboard import png_bytes
from study.tasks.base import Task
from study.tasks.render import BatchRenderer

VIEW_SIZE = 384  # pixels a side: readable on a laptop, cheap to render and send


class SeatView:
    """Renders `task`'s `camera` at `size` x `size` from the task's current state.

    A copy of the task's model with an offscreen buffer of that size gets its own renderer (the
    task's is sized for its small views); the camera's scene options are the task's own, so the
    person sees what that seat sees (an agent never sees its own head)."""

    def __init__(self, task: Task, size: int = VIEW_SIZE, camera: str = "human") -> None:
        self.task, self.size, self.camera = task, size, camera
        model = copy.deepcopy(task.model)
        model.vis.global_.offwidth = max(size, model.vis.global_.offwidth)
        model.vis.global_.offheight = max(size, model.vis.global_.offheight)
        self._option = task.scene_option(camera)  # the task's own view options of that seat
        self._renderer: BatchRenderer | None = BatchRenderer(model, size, size)

    def frame(self, prompt: QueryPrompt | None = None) -> np.ndarray:
        """The seat's view now, uint8 RGB `size` x `size` (`prompt` is ignored: the task's state is
        the prompt's)."""
        if self._renderer is None:
            raise RuntimeError("the seat view is closed")
        return self._renderer.rgb(self.task.data, [(self.camera, self._option)], self.size)[0]

    def png(self, prompt: QueryPrompt | None = None) -> bytes:
        """:meth:`frame` as PNG bytes."""
        return png_bytes(self.frame(prompt))

    def close(self) -> None:
        """Free the renderer (idempotent)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
