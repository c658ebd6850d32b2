"""What the participant's page shows and what it sends back, shared by the session thread (which
shows screens and waits for answers) and the web server's thread (which serves them).

One tab holds the page at a time: the first to connect, or the same tab again (a reload), or any
tab once the holder has gone (a participant who closed the tab comes back). Another tab while the
holder is connected is refused. Answers carry the id of the step they answer; the board takes one
answer per step id and calls any other a duplicate, so a reload, a double click or a retried
request never answers a step twice.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from participants.keylog import MAX_RT, VIA

WAIT_S = 0.25  # the session thread wakes this often while it waits (so Ctrl-C is not held up)


@dataclass(frozen=True)
class Answer:
    """One answer as the page sent it, with the server's clock at its arrival."""

    step_id: str
    key: str
    via: str  # "click" or "key"
    client_rt: float  # seconds, the browser's: from the view and question painted to the answer
    received: float  # the board's clock when it arrived


class Board:
    """The page's state (a JSON-able screen) and the answers and gate passes it sent."""

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self.clock = clock
        self._cond = threading.Condition()
        self._seq = 0
        self._screen: dict[str, Any] = {"page": "waiting", "id": "waiting"}
        self._shown_at = clock()
        self._holder: tuple[str, int] | None = None  # (tab id, connection number) of the live page
        self._connections = 0
        self._answers: dict[str, Answer] = {}
        self._saved: set[str] = set()  # step ids whose answer is on disk
        self._passed: dict[str, dict[str, Any]] = {}  # gate id -> what the page sent with it
        self._seen = 0  # the last screen sent to the page holding it

    # ---- the session's side ------------------------------------------------------------------
    def show(self, screen: dict[str, Any]) -> None:
        """Show `screen` (it needs a unique ``id``: a step id or a gate id)."""
        with self._cond:
            self._seq += 1
            self._screen = {**screen, "seq": self._seq}
            self._shown_at = self.clock()
            self._cond.notify_all()

    def ask(self, screen: dict[str, Any]) -> tuple[Answer, float]:
        """Show a question (``screen["step_id"]`` and its ``options``) and wait for its answer;
        returns it and the server's response time (from showing to arrival, seconds)."""
        step_id = screen["step_id"]
        self.show({**screen, "id": step_id})
        with self._cond:
            shown = self._shown_at
            while step_id not in self._answers:
                self._cond.wait(WAIT_S)
            answer = self._answers[step_id]
        return answer, max(0.0, answer.received - shown)

    def saved(self, step_id: str) -> None:
        """The answer to `step_id` is on disk: the page may say so (and its request returns)."""
        with self._cond:
            self._saved.add(step_id)
            self._cond.notify_all()

    def answered_before(self, step_ids: list[str]) -> None:
        """Steps a resumed log answered before a restart: answers to them are duplicates."""
        with self._cond:
            self._saved.update(step_ids)

    def gate(self, screen: dict[str, Any]) -> dict[str, Any]:
        """Show a page with a continue button (``screen["gate"]``) and wait until it is pressed;
        returns what the page sent with it (e.g. the consent box)."""
        gate = screen["gate"]
        self.show({**screen, "id": gate})
        with self._cond:
            while gate not in self._passed:
                self._cond.wait(WAIT_S)
            return self._passed[gate]

    def wait_seen(self, timeout: float) -> bool:
        """Wait (up to `timeout` s) until a connected page has been sent the current screen (the
        debrief before the process ends); whether it was."""
        deadline = self.clock() + timeout
        with self._cond:
            while self._holder is not None and self._seen < self._seq and self.clock() < deadline:
                self._cond.wait(min(WAIT_S, max(0.0, deadline - self.clock())))
            return self._seen >= self._seq

    # ---- the page's side ---------------------------------------------------------------------
    def connect(self, tab: str) -> int | None:
        """A page of tab `tab` connects: its connection number, or None when another tab holds the
        page (this one is refused). The same tab again takes over from its older connection."""
        with self._cond:
            if self._holder is not None and self._holder[0] != tab:
                return None
            self._connections += 1
            self._holder = (tab, self._connections)
            self._cond.notify_all()
            return self._connections

    def disconnect(self, tab: str, conn: int) -> None:
        """Connection `conn` of `tab` closed: the page is free when it was the holder."""
        with self._cond:
            if self._holder == (tab, conn):
                self._holder = None

    def current(self, conn: int) -> tuple[int, dict[str, Any]] | None:
        """(sequence number, screen) for connection `conn`; None once another connection holds
        the page (this one was superseded)."""
        with self._cond:
            if self._holder is None or self._holder[1] != conn:
                return None
            screen = dict(self._screen)
            if screen.get("step_id") in self._saved:
                screen["saved"] = True
            return self._seq, screen

    def sent(self, conn: int, seq: int) -> None:
        """Connection `conn` was sent screen `seq`."""
        with self._cond:
            if self._holder is not None and self._holder[1] == conn:
                self._seen = max(self._seen, seq)
                self._cond.notify_all()

    def holds(self, tab: str) -> bool:
        with self._cond:
            return self._holder is not None and self._holder[0] == tab

    def submit(self, tab: str, step_id: str, key: str, via: str, client_rt: Any) -> str:
        """Take an answer: "accepted", "duplicate" (the step has its answer), "stale" (not the
        step shown now), "not_yours" (another tab holds the page), "bad_key" or "bad_rt"."""
        with self._cond:
            if self._holder is None or self._holder[0] != tab:
                return "not_yours"
            if step_id in self._answers or step_id in self._saved:
                return "duplicate"
            screen = self._screen
            if screen.get("page") != "question" or screen.get("step_id") != step_id:
                return "stale"
            if key not in {o["key"] for o in screen["options"]}:
                return "bad_key"
            if (not isinstance(client_rt, int | float) or isinstance(client_rt, bool)
                    or not math.isfinite(client_rt) or not 0 <= client_rt <= MAX_RT):
                return "bad_rt"
            self._answers[step_id] = Answer(step_id, key, via if via in VIA else "click",
                                            float(client_rt), self.clock())
            self._cond.notify_all()
            return "accepted"

    def is_saved(self, step_id: str) -> bool:
        with self._cond:
            return step_id in self._saved

    def pass_gate(self, tab: str, gate: str, sent: dict[str, Any]) -> str:
        """The continue button of page `gate`: "passed", "duplicate", "stale", "not_yours" or
        "needs_consent" (a consent page needs its box ticked)."""
        with self._cond:
            if self._holder is None or self._holder[0] != tab:
                return "not_yours"
            if gate in self._passed:
                return "duplicate"
            if self._screen.get("gate") != gate:
                return "stale"
            if self._screen.get("page") == "consent" and sent.get("consent") is not True:
                return "needs_consent"
            self._passed[gate] = {"consent": sent.get("consent") is True}
            self._cond.notify_all()
            return "passed"
