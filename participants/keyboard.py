"""A person answers the robot live at the terminal; every key press goes to a key log.

Each query is printed with its key map; the human-seat view (``prompt.frame``) is written to a PNG
that an image viewer can show (and, through the optional ``on_prompt`` hook, streamed elsewhere,
e.g. to Rerun by the session). Keys are read one at a time in cbreak mode when stdin is a terminal,
and line by line otherwise. A key that is not in the key map is refused and the map shown again.
"""

from __future__ import annotations

import os
import sys
import termios
import time
import tty
from collections.abc import Callable
from pathlib import Path
from typing import TextIO

import cv2
import numpy as np

from participants.base import Participant, QueryPrompt, Response, describe_action
from participants.keylog import KeyEvent, KeyLogWriter
from participants.replay import ResumedAnswers

EOT = "\x04"  # Ctrl-D


class KeyReader:
    """Reads single key presses: raw cbreak mode on a terminal, whole lines otherwise.

    On a terminal the cbreak mode is entered on the first read and kept until :meth:`close`,
    so keys typed ahead are neither echoed nor lost.
    """

    def __init__(self, stream: TextIO | None = None) -> None:
        self.stream = stream if stream is not None else sys.stdin
        try:
            self.fd: int | None = self.stream.fileno()
        except (AttributeError, OSError, ValueError):
            self.fd = None
        self.is_tty = self.fd is not None and os.isatty(self.fd)
        self._saved: list | None = None

    def read_key(self) -> str | None:
        """The next key (on line input: the stripped line), or None at end of input."""
        if not self.is_tty:
            line = self.stream.readline()
            return None if line == "" else line.strip()
        assert self.fd is not None
        if self._saved is None:
            self._saved = termios.tcgetattr(self.fd)
            tty.setcbreak(self.fd, termios.TCSANOW)
        data = os.read(self.fd, 1)
        if not data or data.decode("latin-1") == EOT:
            return None
        if data[0] >= 0x80:  # the rest of a UTF-8 character
            while len(data) < 4:
                try:
                    return data.decode("utf-8")
                except UnicodeDecodeError:
                    data += os.read(self.fd, 1)
            return data.decode("utf-8", errors="replace")
        return data.decode("ascii")

    def close(self) -> None:
        """Give the terminal back in the mode it was found."""
        if self._saved is not None and self.fd is not None:
            termios.tcsetattr(self.fd, termios.TCSANOW, self._saved)
            self._saved = None


VIEW_MIN = 320  # pixels: the smallest side of the view image a person is shown
CAPTION_SCALE = 0.55  # OpenCV font scale of the caption under the view


def _wrap(text: str, width: int) -> list[str]:
    """`text` in lines that fit `width` pixels in the caption's font."""
    def fits(line: str) -> bool:
        return cv2.getTextSize(line, cv2.FONT_HERSHEY_SIMPLEX, CAPTION_SCALE, 1)[0][0] <= width

    lines, line = [], ""
    for word in text.split():
        if line and not fits(f"{line} {word}"):
            lines.append(line)
            line = word
        else:
            line = f"{line} {word}".strip()
    return lines + ([line] if line else [])


def captioned(frame: np.ndarray, caption: list[str] | tuple[str, ...] = ()) -> np.ndarray:
    """An RGB view enlarged (nearest neighbour) until its smaller side is at least ``VIEW_MIN``
    pixels, with ``caption`` written beneath it in black on white, wrapped to the image's width."""
    img = np.ascontiguousarray(frame[..., :3], dtype=np.uint8)
    scale = max(1, -(-VIEW_MIN // min(img.shape[:2])))
    if scale > 1:
        img = cv2.resize(img, (img.shape[1] * scale, img.shape[0] * scale), interpolation=cv2.INTER_NEAREST)
    if not caption:
        return img
    lines = [w for text in caption for w in _wrap(text, img.shape[1] - 12)]
    line_h = int(32 * CAPTION_SCALE) + 6
    band = np.full((line_h * len(lines) + 8, img.shape[1], 3), 255, np.uint8)
    for i, text in enumerate(lines):
        cv2.putText(band, text, (6, line_h * (i + 1)), cv2.FONT_HERSHEY_SIMPLEX, CAPTION_SCALE,
                    (0, 0, 0), 1, cv2.LINE_AA)
    return np.concatenate([img, band], axis=0)


def png_bytes(rgb: np.ndarray) -> bytes:
    """An RGB uint8 view as PNG bytes (BGR for OpenCV)."""
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise OSError("could not encode the view as PNG")
    return buf.tobytes()


def write_view(path: Path, frame: np.ndarray, caption: list[str] | tuple[str, ...] = ()) -> None:
    """Write an RGB view to ``path`` as PNG (BGR for OpenCV) at least ``VIEW_MIN`` pixels a side,
    with ``caption`` beneath it (:func:`captioned`), atomically."""
    img = captioned(frame, caption)
    tmp = path.with_name(path.stem + ".tmp.png")
    if not cv2.imwrite(str(tmp), cv2.cvtColor(img, cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write the view image {tmp}")
    os.replace(tmp, path)


def key_map_rows(prompt: QueryPrompt, width: int = 80) -> list[str]:
    """The key map in aligned columns, as many to a row as fit in ``width`` characters (eight
    answers are four short rows, not one long line)."""
    cells = [f"[{o.key}] {o.label}" for o in prompt.options]
    cell = max(len(c) for c in cells) + 3
    per_row = max(1, min(len(cells), width // cell))
    return ["".join(c.ljust(cell) for c in cells[i:i + per_row]).rstrip()
            for i in range(0, len(cells), per_row)]


class KeyboardParticipant(Participant):
    """A live participant at the keyboard.

    Args:
        participant_id: the participant's id (e.g. "P11").
        keylog: where every key press is appended (optional); a writer that resumed a log
            (``KeyLogWriter(..., resume=True)``) gives back the answers it holds first, without
            asking, and asks live from the first step it has no answer for.
        view_path: PNG file rewritten with the human-seat view at each query (optional), at least
            ``VIEW_MIN`` pixels a side with a caption.
        view: renders the seat's view for ``view_path`` (e.g. MuJoCo's human camera at a size a
            person can read); default: the prompt's own frame, enlarged.
        on_prompt: called with each prompt before it is shown (e.g. to stream it to Rerun).
        reader: key source (default: stdin); ``out``: where prompts are printed (default: stdout).
        clock: seconds, monotonic; key-log times are measured from construction (continuing a
            resumed log's last time).
    """

    def __init__(self, participant_id: str, *, keylog: KeyLogWriter | None = None,
                 view_path: str | os.PathLike[str] | None = None,
                 view: Callable[[QueryPrompt], np.ndarray] | None = None,
                 on_prompt: Callable[[QueryPrompt], None] | None = None,
                 reader: KeyReader | None = None, out: TextIO | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.participant_id = participant_id
        self.keylog = keylog
        self.view_path = Path(view_path) if view_path is not None else None
        self.view = view
        self.on_prompt = on_prompt
        self.reader = reader or KeyReader()
        self.out = out or sys.stdout
        self.clock = clock
        self._t0 = clock() - (keylog.last_t if keylog is not None else 0.0)
        self.resumed = ResumedAnswers(keylog.resumed if keylog is not None else None)

    def _say(self, text: str) -> None:
        self.out.write(text)
        self.out.flush()

    def _keys(self, prompt: QueryPrompt) -> str:
        return "".join(f"  {row}\n" for row in key_map_rows(prompt))

    def _show(self, prompt: QueryPrompt) -> None:
        view = f"  (your view: {self.view_path})\n" if self.view_path and prompt.frame is not None else ""
        self._say(f"\n[episode {prompt.episode} step {prompt.step}] Robot asks ({prompt.query}): "
                  f"{prompt.text}\n{view}{self._keys(prompt)}key> ")

    def _log(self, event: KeyEvent) -> None:
        if self.keylog is not None:
            self.keylog.write(event)

    def _write_view(self, prompt: QueryPrompt) -> None:
        if self.view_path is None or prompt.frame is None:
            return
        frame = self.view(prompt) if self.view is not None else prompt.frame
        write_view(self.view_path, frame, (f"Your view from your seat (episode {prompt.episode}, step {prompt.step})",
                                           f"The robot asks: {prompt.text}", "Answer in the terminal."))

    def answer(self, prompt: QueryPrompt) -> Response:
        """Show the query, read keys until one in the key map, log every press (a resumed log's
        answer to this step is given back without asking)."""
        if (given := self.resumed.answer(prompt)) is not None:
            return given
        if self.on_prompt is not None:
            self.on_prompt(prompt)
        self._write_view(prompt)
        self._show(prompt)
        shown = self.clock()
        while True:
            key = self.reader.read_key()
            now = self.clock()
            if key is None:
                raise EOFError(f"input ended before episode {prompt.episode} step {prompt.step} "
                               "was answered")
            t = round(now - self._t0, 6)
            opt = prompt.option_for_key(key)
            base = {"t": t, "episode": prompt.episode, "step": prompt.step, "query": prompt.query,
                    "key": key}
            if opt is None:
                self._log(KeyEvent(**base))
                self._say(f"{key!r} is not an answer here. Press one of:\n{self._keys(prompt)}key> ")
                continue
            rt = round(now - shown, 6)
            self._log(KeyEvent(**base, symbol=opt.symbol, rt=rt))
            self._say(f"{key} -> {opt.label}\n")
            return Response(symbol=opt.symbol, response_time=rt)

    def robot_did(self, action: str, done: bool) -> None:
        """Say what the robot did, once the live part has begun (a step where it only waits is
        not worth a line)."""
        if not self.resumed.pending and action not in ("idle", "none"):
            self._say(f"  {describe_action(action)}\n")

    def close(self) -> None:
        """Restore the terminal and close the key log."""
        self.reader.close()
        if self.keylog is not None:
            self.keylog.close()
