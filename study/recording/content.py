"""What a recording shows besides the raw numbers: image encodings, the sampled-view mosaic, the
dialogue transcript and the class table (numpy and OpenCV; no rerun).

Images are stored encoded (docs/RECORDING.md, "Layout"): the task cameras as PNG (lossless; flat
renders compress ~15x), the mosaics of sampled human views as JPEG (quality
:data:`VIEWS_JPEG_QUALITY`: ~35 dB PSNR on the decoders' 64x64 images, a tenth of the raw bytes,
where lossless PNG keeps a third).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, TypedDict

import cv2
import numpy as np

if TYPE_CHECKING:  # type only: the recording sits below the session package (docs/ARCHITECTURE.md)
    from study.session.query_policy import Decision

MAX_VIEWS = 8  # views per mosaic: 8 x 64x64x3 per method and step keeps files small
VIEWS_JPEG_QUALITY = 90


def mosaic(views: np.ndarray, max_views: int = MAX_VIEWS) -> np.ndarray:
    """Tile up to `max_views` images [N,H,W,3] into one grid image (rows of up to 4)."""
    views = np.asarray(views)
    if views.ndim != 4 or views.shape[-1] != 3 or len(views) == 0:
        raise ValueError(f"human views must be an array [N,H,W,3] with N >= 1, got shape {views.shape}")
    views = views[:max_views]
    n, h, w, _ = views.shape
    cols = min(4, n)
    rows = math.ceil(n / cols)
    out = np.zeros((rows * h, cols * w, 3), dtype=np.uint8)
    for i, v in enumerate(views):
        r, c = divmod(i, cols)
        out[r * h:(r + 1) * h, c * w:(c + 1) * w] = v
    return out


def _encode(image: np.ndarray, ext: str, params: list[int]) -> bytes:
    rgb = np.ascontiguousarray(np.asarray(image, dtype=np.uint8))
    if rgb.ndim != 3 or rgb.shape[-1] != 3:
        raise ValueError(f"an RGB image [H,W,3] is needed, got shape {rgb.shape}")
    ok, buf = cv2.imencode(ext, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), params)
    if not ok:
        raise ValueError(f"OpenCV could not encode a {rgb.shape} image as {ext}")
    return buf.tobytes()


def png(image: np.ndarray) -> bytes:
    """An RGB uint8 image [H,W,3] as PNG bytes (lossless; the same image gives the same bytes)."""
    return _encode(image, ".png", [cv2.IMWRITE_PNG_COMPRESSION, 6])


def jpeg(image: np.ndarray, quality: int = VIEWS_JPEG_QUALITY) -> bytes:
    """An RGB uint8 image [H,W,3] as JPEG bytes of `quality` (deterministic for the same image)."""
    return _encode(image, ".jpg", [cv2.IMWRITE_JPEG_QUALITY, int(quality)])


def classes_markdown(classes: Sequence[str]) -> str:
    """The belief classes as a table: bar number (the chart's x axis, left to right) -> class."""
    rows = "\n".join(f"| {i} | {c.replace('_', ' ')} |" for i, c in enumerate(classes))
    return f"bars from the left:\n\n| bar | class |\n| ---: | --- |\n{rows}"


class DialogEntry(TypedDict):
    """One exchange as the participant saw it (`study.recording.writer.dialog_entry`)."""

    query: str  # the question's text
    answer: str  # the answer's label
    response_time_s: float | None


def _md(text: object) -> str:
    """`text` with the characters markdown would read as markup escaped."""
    out = str(text)
    for ch in "\\*_`[]|<>#":
        out = out.replace(ch, "\\" + ch)
    return out


class DialogueDocument:
    """One task's transcript of the current episode, as markdown: each exchange is the robot's
    question, then the participant's answer, then the step and response time. Episodes are
    numbered from 1 (the recording's data index stays 0-based); a negative index is a task's
    practice episode, headed as one."""

    def __init__(self) -> None:
        self.episode = 0
        self.lines: list[str] = []

    def begin(self, episode: int) -> None:
        """A new episode (`episode`: the 0-based index of the results): an empty transcript."""
        self.episode, self.lines = int(episode) + 1, []

    def exchange(self, t: int, dialog: DialogEntry) -> None:
        """The robot asked ``dialog["query"]`` at step `t` and the participant answered."""
        rt = dialog.get("response_time_s")
        when = f"step {t}" + ("" if rt is None else f", {float(rt):.2f} s")
        self.lines.append(f"- {_md(dialog.get('query', ''))} → **{_md(dialog.get('answer', ''))}** ({when})")

    def decision(self, t: int, decision: Decision) -> None:
        """What an information-gain robot weighed before step `t`, and what it chose."""
        gains = ", ".join(f"{_md(q)} {g:.2f}" for q, g in decision.gains.items())
        choice = f"asks {_md(decision.query)}" if decision.query != "none" else "asks nothing"
        self.lines.append(f"- *robot, step {t}: {choice}, action {_md(decision.action)} (expected gain in nats "
                          f"{gains}; cost {decision.cost:.2f}, P(human sees) {decision.visibility:.2f})*")

    def markdown(self) -> str:
        """The transcript so far."""
        body = "\n".join(self.lines) if self.lines else "*no question yet*"
        title = "Practice episode" if self.episode <= 0 else f"Episode {self.episode}"
        return f"**{title}**\n\n{body}"
