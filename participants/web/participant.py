"""The web participant: a person answers in a browser, each answer written to the key log.

A :class:`WebSession` is one participant's page across its tasks (the board, the server, the
consent and the debrief); a :class:`WebParticipant` is that person in one task (one key log). At
its first question a task shows its instructions (after the consent, where one is asked); each
question shows the seat's view, the robot's question and a button per answer with its key; what
the robot did since the last answer is shown above it; an episode's end waits for the person to
go on; the last task's end shows the debrief.

The answer is flushed and fsynced to the key log before the page is told it is saved and before
the session goes on. A key log that already holds answers (a restarted session) gives them back
without asking, and the page takes over at the first step it has no answer for.
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from participants.base import Participant, QueryPrompt, Response, describe_action
from participants.keyboard import captioned, png_bytes
from participants.keylog import PRACTICE_EPISODE, KeyEvent, KeyLogWriter
from participants.replay import ResumedAnswers
from participants.web import DEFAULT_PORT, LOOPBACK
from participants.web.board import Board
from participants.web.server import WebServer
from participants.web.texts import DEBRIEF


@dataclass(frozen=True)
class TaskPlan:
    """What the page says about one task of the participant."""

    task: str
    title: str  # the task's display name
    instructions: str
    episodes: int  # episodes of the study proper
    practice: bool  # a practice episode comes first
    index: int = 0  # the task's place in the participant's order
    count: int = 1  # tasks in all


def step_id(task: str, episode: int, step: int) -> str:
    """The id a step's answer carries (the same after a restart)."""
    return f"{task}/{episode}/{step}"


def png_data_url(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def frame_png(frame: np.ndarray) -> bytes:
    """A prompt's own frame as PNG, enlarged to a size a person can read."""
    return png_bytes(captioned(frame))


def _write_json(path: Path, obj: dict[str, Any]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(json.dumps(obj, indent=2) + "\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


class WebSession:
    """One participant's page across its tasks: a :class:`Board` served on `host`:`port`.

    `consent`: the text of a consent box to tick before anything else (None: none is asked);
    `consent_record`: a JSON file noting that it was given (so a restarted session does not ask
    again). `say`: where the address is announced."""

    def __init__(self, participant_id: str, *, host: str = LOOPBACK, port: int = DEFAULT_PORT,
                 token: str | None = None, consent: str | None = None, consent_record: Path | None = None,
                 debrief: str = DEBRIEF, say: Callable[[str], None] = print) -> None:
        self.participant_id, self.consent, self.consent_record = participant_id, consent, consent_record
        self.debrief_text = debrief
        self.board = Board()
        self.server = WebServer(self.board, host, port, token)
        self.consented = consent is None or (consent_record is not None and consent_record.is_file())
        say(f"{participant_id}: the study page is at {self.server.url} - open it in a web browser "
            "(Chromium, Chrome or Firefox) on this machine")

    @property
    def url(self) -> str:
        return self.server.url

    def ensure_consent(self, progress: str) -> None:
        """Ask for the consent (once) and note it in the consent record."""
        if self.consented:
            return
        self.board.gate({"page": "consent", "gate": "consent", "title": "Consent", "text": self.consent,
                         "progress": progress, "button": "I agree - continue"})
        if self.consent_record is not None:
            self.consent_record.parent.mkdir(parents=True, exist_ok=True)
            _write_json(self.consent_record, {
                "participant": self.participant_id, "consented": True,
                "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "text_sha256": hashlib.sha256(str(self.consent).encode("utf-8")).hexdigest()})
        self.consented = True

    def debrief(self, outcome: list[str]) -> None:
        self.board.show({"page": "debrief", "id": "debrief", "title": "Thank you", "text": self.debrief_text,
                         "outcome": list(outcome), "progress": f"{self.participant_id} - finished"})

    def close(self, linger: float = 5.0) -> None:
        """Stop serving, once a connected page has been sent the last screen (up to `linger` s)."""
        self.board.wait_seen(linger)
        self.server.close()


class WebParticipant(Participant):
    """A person in a browser, in one task (`plan`), answering into `keylog`.

    `view` renders the prompt's view as PNG bytes at a size a person can read (the session renders
    MuJoCo's human camera large); default: the prompt's own frame, enlarged. `clock`: seconds,
    monotonic; key-log times continue from a resumed log's last time."""

    def __init__(self, session: WebSession, plan: TaskPlan, keylog: KeyLogWriter,
                 view: Callable[[QueryPrompt], bytes] | None = None,
                 on_task_end: Callable[[], None] | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.participant_id = session.participant_id
        self.session, self.plan, self.keylog, self.view = session, plan, keylog, view
        self.on_task_end, self.clock = on_task_end, clock
        self._t0 = clock() - keylog.last_t
        self.resumed = ResumedAnswers(keylog.resumed)
        before = keylog.resumed.answers if keylog.resumed is not None else []
        session.board.answered_before([step_id(plan.task, e.episode, e.step) for e in before])
        self.started = bool(before)  # its instructions were shown before a restart
        self.episodes_done = 0
        self.outcome: list[str] = []  # what happened since the last answer, in words
        self.episode_over: int | None = None  # an episode that ended: the page waits to go on

    def progress(self, episode: int) -> str:
        p = self.plan
        where = ("practice episode (it does not count)" if episode == PRACTICE_EPISODE
                 else f"episode {episode + 1} of {p.episodes}")
        return f"{self.participant_id} - {p.title}: {where} - task {p.index + 1} of {p.count}"

    def _gates(self, prompt: QueryPrompt) -> None:
        """The pages before a question: consent, the task's instructions, an episode's end."""
        p, board = self.plan, self.session.board
        self.session.ensure_consent(self.progress(prompt.episode))
        if not self.started:
            self.started = True
            first = "the practice episode" if p.practice else f"episode 1 of {p.episodes}"
            board.gate({"page": "instructions", "gate": f"instructions/{p.task}", "title": p.title,
                        "text": p.instructions, "progress": self.progress(prompt.episode),
                        "button": f"Start {first}"})
        elif self.episode_over is not None:
            ended, self.episode_over = self.episode_over, None
            title = ("The practice episode is over" if ended == PRACTICE_EPISODE
                     else f"Episode {ended + 1} of {p.episodes} is over")
            many = f"{p.episodes} episodes" if p.episodes > 1 else "one episode"
            text = (f"Now the study proper begins: {many}. They work the same way."
                    if ended == PRACTICE_EPISODE else "Take a breath; the next episode starts when you are ready.")
            board.gate({"page": "between", "gate": f"after/{p.task}/{ended}", "title": title, "text": text,
                        "outcome": list(self.outcome), "progress": self.progress(prompt.episode),
                        "button": f"Start episode {ended + 2} of {p.episodes}"})
            self.outcome = []

    def _screen(self, prompt: QueryPrompt) -> dict[str, Any]:
        png = self.view(prompt) if self.view is not None else (
            frame_png(prompt.frame) if prompt.frame is not None else None)
        return {"page": "question", "step_id": step_id(self.plan.task, prompt.episode, prompt.step),
                "progress": self.progress(prompt.episode), "practice": prompt.episode == PRACTICE_EPISODE,
                "question": prompt.text, "step": prompt.step, "outcome": list(self.outcome),
                "options": [{"key": o.key, "label": o.label} for o in prompt.options],
                "image": png_data_url(png) if png is not None else None,
                "image_alt": f"What you see from your seat now (step {prompt.step})"}

    def answer(self, prompt: QueryPrompt) -> Response:
        """Show the question (after any page before it), wait for the answer, write it to the key
        log (flushed and fsynced) and only then tell the page it is saved."""
        if (given := self.resumed.answer(prompt)) is not None:
            self.episode_over = None  # the log went on past that episode's end: no page for it
            return given
        self._gates(prompt)
        screen = self._screen(prompt)
        got, server_rt = self.session.board.ask(screen)
        opt = prompt.option_for_key(got.key)
        assert opt is not None  # the board takes only the keys the screen offers
        rt = round(got.client_rt, 6)
        self.keylog.write(KeyEvent(t=round(max(self.clock() - self._t0, self.keylog.last_t), 6),
                                   episode=prompt.episode, step=prompt.step, query=prompt.query, key=got.key,
                                   symbol=opt.symbol, rt=rt, server_rt=round(server_rt, 6), via=got.via))
        self.session.board.saved(screen["step_id"])
        self.outcome = [f"You answered: {opt.label}."]
        return Response(symbol=opt.symbol, response_time=rt)

    def robot_did(self, action: str, done: bool) -> None:
        """Note what the robot did; at an episode's end the page waits to go on (the last task's
        last episode: the debrief)."""
        if action not in ("idle", "none"):
            self.outcome.append(describe_action(action))
        if not done:
            return
        self.episodes_done += 1
        if self.episodes_done < self.plan.episodes + int(self.plan.practice):
            self.episode_over = self.episodes_done - 1 - int(self.plan.practice)
            return
        self.keylog.close()  # the task's last answer is written
        if self.on_task_end is not None:
            self.on_task_end()
        if self.plan.index == self.plan.count - 1:
            self.session.debrief(self.outcome)

    def close(self) -> None:
        """Close the key log (every line is already on disk)."""
        self.keylog.close()
