"""A protocol's web participant (`kind = "web"`) in a session: its page (one per participant in
this process, kept across its tasks), its key log per task (resumed where one exists, so a
restarted session goes on at the first unanswered step), the seat's view rendered large and the
texts (the protocol's, else the defaults). `protocol` is a `study.session.protocol.load.Protocol`
and `spec` one of its participants (read by attribute: this package sits below the session).

The page is served by the process that runs the participant: a worker process of a pool (or a
Ray worker) cannot, so a web participant needs `--jobs 1` and the local executor.
"""

from __future__ import annotations

import atexit
import multiprocessing
import os
from pathlib import Path
from typing import Any

from participants.keylog import PRACTICE_EPISODE, KeyLogError, KeyLogHeader, KeyLogWriter
from participants.web.participant import TaskPlan, WebParticipant, WebSession
from participants.web.server import PortError
from participants.web.texts import DEBRIEF
from study.errors import UserError
from study.web.view import SeatView

PRACTICE_SEED_BASE = 1 << 48  # practice task seeds lie above every episode seed (1000 * seed + e)
TOKEN_ENV = "LEAPT_WEB_TOKEN"  # the access token of a page served on another interface than loopback
_PAGES: dict[str, WebSession] = {}  # participant id -> its page in this process
_VIEWS: list[SeatView] = []


def practice_seed(participant_seed: int) -> int:
    """The task seed of a participant's practice episode (the same in every task)."""
    return PRACTICE_SEED_BASE + participant_seed


def default_instructions(task: Any) -> str:
    """The instructions of a task that the protocol gives none for, from what the task declares
    (its name, its questions and its answers' wording)."""
    questions = [f'"{task.vocab.query_text[q]}"' for q in task.vocab.queries if q != "none"]
    return (f"In {task.display_name} you and a robot share a scene. The picture shows what you see "
            f"from your seat; the robot sees the scene from its own place. Now and then the robot asks "
            f"you a question: {', '.join(questions)}.\n\n"
            "Answer what you see from your seat, as well as you can. If you cannot see what it asks "
            "about, choose the answer that says so. Answer with the buttons, or press the key shown on "
            "each button. After each answer you are told what the robot did.\n\n"
            "Take your time: there is no need to hurry, but please stay with the study until the end "
            "of each episode.")


def keylog_path(spec: Any, task: str, out: Path) -> Path:
    """Where the participant's key log of `task` is written: the protocol's path, else
    `<session folder>/keylogs/<id>_<task>.jsonl`."""
    return spec.keylogs.get(task) or out / "keylogs" / f"{spec.id}_{task}.jsonl"


def web_header(protocol: Any, spec: Any, task: str) -> KeyLogHeader:
    """The header of the participant's key log of `task` under `protocol`."""
    seeds: dict[str, Any] = {"session": spec.seed, "episodes": protocol.episode_seeds(spec)}
    if spec.web is not None and spec.web.practice:
        seeds["practice"] = practice_seed(spec.seed)
    return KeyLogHeader(task=task, participant=spec.id, protocol_checksum=protocol.sha256, seeds=seeds,
                        device="web")


def _page(protocol: Any, spec: Any, out: Path) -> WebSession:
    """The participant's page, started on first use (another participant's page is closed first:
    one page, one port, at a time)."""
    if spec.id in _PAGES:
        return _PAGES[spec.id]
    close_pages()
    web = spec.web
    assert web is not None
    try:
        page = WebSession(spec.id, host=web.host, port=web.port, token=os.environ.get(TOKEN_ENV) or None,
                          consent=web.consent, consent_record=out / "keylogs" / f"{spec.id}.consent.json",
                          debrief=web.debrief or DEBRIEF)
    except PortError as err:
        raise UserError(f"{protocol.path}: web participant {spec.id}: {err} (its `port` key)") from None
    _PAGES[spec.id] = page
    return page


def web_participant(protocol: Any, spec: Any, task: Any, out: Path) -> WebParticipant:
    """The web participant of `spec` in the running `task` (its state is what the page shows)."""
    if multiprocessing.parent_process() is not None:
        raise UserError(f"{protocol.path}: participant {spec.id} takes part in a browser, and only the "
                        "process that serves its page can run it; run the protocol with --jobs 1 "
                        "(and the local executor)")
    page = _page(protocol, spec, out)
    index = next(i for i, s in enumerate(protocol.participants) if s.id == spec.id)
    order = protocol.task_order(index)
    web = spec.web
    assert web is not None
    plan = TaskPlan(task.name, task.display_name, web.instructions.get(task.name) or default_instructions(task),
                    protocol.episodes_per_task, web.practice, order.index(task.name), len(order))
    path = keylog_path(spec, task.name, out)
    try:
        writer = KeyLogWriter(path, web_header(protocol, spec, task.name), resume=True)
    except KeyLogError as err:
        raise UserError(f"{err} (the key log of web participant {spec.id} in {protocol.path}); move it "
                        "aside to start this participant afresh") from None
    view = SeatView(task)
    _VIEWS.append(view)
    return WebParticipant(page, plan, writer, view=view.png, on_task_end=view.close)


def close_pages() -> None:
    """Stop every page this process serves and free the views' renderers (at exit, too)."""
    for page in _PAGES.values():
        page.close()
    _PAGES.clear()
    for view in _VIEWS:
        view.close()
    _VIEWS.clear()


atexit.register(close_pages)
__all__ = ["PRACTICE_EPISODE", "close_pages", "default_instructions", "keylog_path", "practice_seed",
           "web_header", "web_participant"]
