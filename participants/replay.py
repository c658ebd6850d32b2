"""Replays a key log exactly: the same keys at the same steps, with the recorded response times.

A session replayed from a key log is the session that was recorded, byte for byte in the results,
as long as the task and the robot policy are the same. Any divergence (another task or protocol,
a step without an answer, a key the query does not offer) raises :class:`KeyLogError` naming the
file and line.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable

from participants.base import Participant, QueryPrompt, Response
from participants.keylog import KeyEvent, KeyLog, KeyLogError, read_keylog


class ReplayParticipant(Participant):
    """Answers from a key log.

    Args:
        log: a key-log path or a :class:`KeyLog` already read.
        task: the task being run; a log recorded for another task is refused.
        protocol_checksum: the protocol being run; a log bound to another protocol is refused
            (None: not checked).
        pace: 0 answers as fast as possible; 1 waits each recorded response time (recorded pace);
            other values scale it.
        tolerate_truncation: replay the answers kept before a truncated last line (else refuse).
        sleep: how waiting is done (for tests).
    """

    def __init__(self, log: KeyLog | str | os.PathLike[str], *, task: str | None = None,
                 protocol_checksum: str | None = None, pace: float = 0.0,
                 tolerate_truncation: bool = False,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        if not 0 <= pace < float("inf"):
            raise ValueError(f"pace must be a finite number >= 0, got {pace}")
        self.log = log if isinstance(log, KeyLog) else read_keylog(
            log, tolerate_truncation=tolerate_truncation)
        h = self.log.header
        if task is not None and h.task != task:
            raise KeyLogError(self.log.path, 1, f"recorded for task {h.task!r}, not {task!r}")
        if protocol_checksum is not None and h.protocol_checksum != protocol_checksum:
            raise KeyLogError(self.log.path, 1, f"recorded for protocol {h.protocol_checksum!r}, "
                                                f"not {protocol_checksum!r}")
        self.participant_id = h.participant
        self.pace = pace
        self._sleep = sleep
        self._answers = self.log.answers
        self._next = 0

    def _end_line(self) -> int:
        last = self.log.events[-1].line if self.log.events else 1
        return last + 1

    def answer(self, prompt: QueryPrompt) -> Response:
        """The recorded answer for this prompt's episode and step."""
        path = self.log.path
        want = (prompt.episode, prompt.step)
        asked = f"episode {prompt.episode} step {prompt.step} (query {prompt.query!r})"
        if self._next >= len(self._answers):
            cut = f"; {self.log.truncated.what}" if self.log.truncated else ""
            raise KeyLogError(path, self._end_line(),
                              f"missing step: the log ends with no answer for {asked}{cut}")
        e = self._answers[self._next]
        got = (e.episode, e.step)
        if got > want:
            raise KeyLogError(path, e.line, f"missing step: no answer for {asked}; the next "
                                            f"answer is for episode {e.episode} step {e.step}")
        if got < want:
            raise KeyLogError(path, e.line, f"the answer for episode {e.episode} step {e.step} was "
                                            f"never asked for (the robot now asks {asked}); the "
                                            "session has diverged from the recording")
        if e.query != prompt.query:
            raise KeyLogError(path, e.line, f"answers query {e.query!r} but the robot asks {asked}")
        opt = prompt.option_for_key(e.key)
        if opt is None:
            raise KeyLogError(path, e.line, f"unknown key {e.key!r} for query {prompt.query!r} "
                                            f"(key map: {prompt.key_map()})")
        if opt.symbol != e.symbol:
            raise KeyLogError(path, e.line, f"key {e.key!r} means {opt.symbol!r} here but the log "
                                            f"recorded {e.symbol!r}")
        assert e.rt is not None
        self._next += 1
        if self.pace > 0:
            self._sleep(e.rt * self.pace)
        return Response(symbol=opt.symbol, response_time=e.rt)

    def remaining(self) -> list[KeyEvent]:
        """Recorded answers not yet replayed."""
        return self._answers[self._next:]

    def assert_consumed(self, episodes: int | None = None) -> None:
        """Raise :class:`KeyLogError` if the log holds answers the session never asked for.

        With `episodes`, only answers of episodes 0..episodes-1 count: a log may hold more
        episodes than a protocol runs.
        """
        rest = [e for e in self.remaining() if episodes is None or e.episode < episodes]
        if rest:
            e = rest[0]
            raise KeyLogError(self.log.path, e.line, f"{len(rest)} recorded answer(s) were never "
                                                     f"asked for, from episode {e.episode} step "
                                                     f"{e.step} (the session has diverged from "
                                                     "the recording)")


class ResumedAnswers:
    """The answers a resumed key log already holds (``KeyLogWriter.resumed``), given back in order
    before a live participant asks anything: a restarted session replays them to the first step
    they do not answer, where the person takes over. Each step is answered once, by the log or
    live, never both."""

    def __init__(self, log: KeyLog | None) -> None:
        self._replay = ReplayParticipant(log) if log is not None and log.answers else None

    @property
    def pending(self) -> bool:
        """Whether recorded answers remain to be given back."""
        return self._replay is not None and bool(self._replay.remaining())

    def answer(self, prompt: QueryPrompt) -> Response | None:
        """The recorded answer to ``prompt`` while any remain (a log that diverges from the session
        raises :class:`KeyLogError`); None once the live part begins."""
        if not self.pending:
            return None
        assert self._replay is not None
        return self._replay.answer(prompt)
