"""The key-log file format: what a live participant pressed, and when (see docs/KEYLOG.md).

JSON lines. Line 1 is a header object; every further line is one key press. Each line is written,
flushed and fsynced on its own, so a session cut short keeps every answer given before the cut.
Reading validates everything and raises :class:`KeyLogError` naming file, line and the problem.

Version 2 (written now) adds what a browser participant needs: the device in the header
(``keyboard`` or ``web``), the practice episode (episode -1, its task seed ``seeds.practice``) and,
per answer, the server's own response time (``server_rt``) and how it was given (``via``). Version
1 logs read as before (device ``keyboard``, no practice).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import IO, Any

FORMAT = "leapt-keylog"
FORMAT_VERSION = 2
READ_VERSIONS = (1, 2)
UNBOUND = "unbound"  # protocol checksum of a log recorded outside any protocol
MAX_RT = 86_400.0  # seconds; a response time beyond a day is not from a live session
DEVICES = ("keyboard", "web")
VIA = ("key", "click")  # how a web answer was given
PRACTICE_EPISODE = -1  # the episode number of a task's practice episode (version 2)


class KeyLogError(ValueError):
    """A key log that cannot be replayed; the message names file, line and what is wrong.

    ``kept`` holds the answers read before the problem (for a truncated last line: every answer
    before it).
    """

    def __init__(self, path: str | os.PathLike[str], line: int | None, what: str,
                 kept: list[KeyEvent] | None = None) -> None:
        where = f"{path}:{line}" if line is not None else f"{path}"
        super().__init__(f"key log {where}: {what}")
        self.path = str(path)
        self.line = line
        self.what = what
        self.kept = list(kept or [])


@dataclass(frozen=True)
class KeyLogHeader:
    """Line 1 of a key log."""

    task: str
    participant: str
    protocol_checksum: str = UNBOUND
    seeds: dict[str, Any] = field(default_factory=dict)
    device: str = "keyboard"  # what the answers were given on: "keyboard" (a terminal) or "web"
    format: str = FORMAT
    version: int = FORMAT_VERSION

    def to_json(self) -> str:
        d = {"format": self.format, "version": self.version, "task": self.task,
             "protocol_checksum": self.protocol_checksum, "participant": self.participant,
             "seeds": self.seeds}
        if self.version >= 2:
            d["device"] = self.device
        return json.dumps(d)


@dataclass(frozen=True)
class KeyEvent:
    """One key press. ``symbol`` is None for a refused key; ``rt`` (seconds from the query being
    shown to this press) is set only on the accepted press that answers the query.

    A web answer's ``rt`` is the browser's time (from the view and question being painted to the
    click or key); ``server_rt`` the server's (from the step being published to the answer
    arriving); ``via`` says whether it was a click or a key."""

    t: float  # seconds since the session started
    episode: int  # -1: the practice episode
    step: int
    query: str
    key: str
    symbol: str | None = None
    rt: float | None = None
    server_rt: float | None = None
    via: str | None = None
    line: int = field(default=0, compare=False)  # line number in the file it was read from

    @property
    def accepted(self) -> bool:
        return self.symbol is not None

    @property
    def practice(self) -> bool:
        return self.episode == PRACTICE_EPISODE

    def to_json(self) -> str:
        d = asdict(self)
        d.pop("line")
        for k in OPTIONAL_EVENT_FIELDS:  # absent, not null, where unused: a keyboard line as in v1
            if d[k] is None:
                d.pop(k)
        return json.dumps(d)


@dataclass
class KeyLog:
    """A key log read back: the header, every event, and the truncation problem if tolerated."""

    path: Path
    header: KeyLogHeader
    events: list[KeyEvent]
    truncated: KeyLogError | None = None

    @property
    def answers(self) -> list[KeyEvent]:
        """The accepted presses, in order: one per answered query."""
        return [e for e in self.events if e.accepted]


class KeyLogWriter:
    """Appends a key log line by line; each line is flushed and fsynced before returning.

    ``resume=True`` continues an existing log with the same header (a session restarted after a
    crash or a stop): a last line cut short is removed, ``resumed`` holds what was there and
    ``last_t`` its last time, and new lines are appended. Without it an existing file is refused
    (or replaced with ``overwrite``)."""

    def __init__(self, path: str | os.PathLike[str], header: KeyLogHeader, *,
                 overwrite: bool = False, resume: bool = False) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.resumed: KeyLog | None = None
        self._last_t = float("-inf")
        if resume and self.path.is_file() and b"\n" in self.path.read_bytes():
            self.resumed = _resumable(self.path, header)
            self._f: IO[str] = open(self.path, "a", encoding="utf-8")
            if self.resumed.events:
                self._last_t = self.resumed.events[-1].t
            return
        self._f = open(self.path, "w" if overwrite or resume else "x", encoding="utf-8")
        self._write(header.to_json())

    @property
    def last_t(self) -> float:
        """The time of the last line written (0 before any)."""
        return max(self._last_t, 0.0)

    def _write(self, line: str) -> None:
        self._f.write(line + "\n")
        self._f.flush()
        os.fsync(self._f.fileno())

    def write(self, event: KeyEvent) -> None:
        """Append one key press (times must not go backwards)."""
        if event.t < self._last_t:
            raise ValueError(f"key event at t={event.t} is earlier than the last one ({self._last_t})")
        self._last_t = event.t
        self._write(event.to_json())

    def close(self) -> None:
        """Close the file (every line is already on disk)."""
        if not self._f.closed:
            self._f.close()


def _resumable(path: Path, header: KeyLogHeader) -> KeyLog:
    """The log at `path` read back for appending: its header must be `header`; a truncated last
    line is cut off the file (it held no whole answer)."""
    log = read_keylog(path, tolerate_truncation=True)
    if log.header != header:
        raise KeyLogError(path, 1, f"cannot be resumed: it was started as {log.header.to_json()}, this "
                                   f"session writes {header.to_json()}; resume with the same task, "
                                   "participant, seed, episodes and protocol, or start a new log")
    raw = path.read_bytes()
    if not raw.endswith(b"\n"):
        with open(path, "r+b") as f:
            f.truncate(raw.rfind(b"\n") + 1)
            f.flush()
            os.fsync(f.fileno())
    return log


_HEADER_KEYS = {"format", "version", "task", "protocol_checksum", "participant", "seeds"}
_EVENT_TYPES: dict[str, tuple[type, ...]] = {
    "t": (int, float), "episode": (int,), "step": (int,), "query": (str,), "key": (str,),
    "symbol": (str, type(None)), "rt": (int, float, type(None)),
}
#: event fields of version 2 that a line may leave out (a keyboard answer has none of them)
_OPTIONAL_TYPES: dict[str, tuple[type, ...]] = {"server_rt": (int, float), "via": (str,)}
OPTIONAL_EVENT_FIELDS = tuple(_OPTIONAL_TYPES)


def _parse_header(path: Path, obj: Any) -> KeyLogHeader:
    if not isinstance(obj, dict):
        raise KeyLogError(path, 1, "the header is not a JSON object")
    if obj.get("format") != FORMAT:
        raise KeyLogError(path, 1, f"format is {obj.get('format')!r}, expected {FORMAT!r}")
    version = obj.get("version")
    if isinstance(version, bool) or version not in READ_VERSIONS:
        raise KeyLogError(path, 1, f"format version {version!r} is not supported "
                                   f"(this reader reads versions {', '.join(map(str, READ_VERSIONS))})")
    missing = sorted((_HEADER_KEYS | ({"device"} if version >= 2 else set())) - obj.keys())
    if missing:
        raise KeyLogError(path, 1, f"the header lacks {', '.join(missing)}")
    if not isinstance(obj["seeds"], dict):
        raise KeyLogError(path, 1, "header field seeds is not an object")
    for k in ("task", "protocol_checksum", "participant"):
        if not isinstance(obj[k], str):
            raise KeyLogError(path, 1, f"header field {k} is not a string")
    device = obj.get("device", "keyboard")
    if device not in DEVICES:
        raise KeyLogError(path, 1, f"header field device is {device!r}, expected one of {list(DEVICES)}")
    _check_seeds(path, obj["seeds"], version)
    return KeyLogHeader(task=obj["task"], participant=obj["participant"],
                        protocol_checksum=obj["protocol_checksum"], seeds=obj["seeds"], device=device,
                        version=version)


def _check_seeds(path: Path, seeds: dict, version: int) -> None:
    if "session" in seeds and not _whole(seeds["session"]):
        raise KeyLogError(path, 1, f"header field seeds.session must be a whole number >= 0, "
                                   f"got {seeds['session']!r}")
    eps = seeds.get("episodes", [])
    if not isinstance(eps, list) or not all(_whole(e) for e in eps):
        raise KeyLogError(path, 1, "header field seeds.episodes must be a list of whole numbers "
                                   f">= 0 (one task seed per episode), got {eps!r}")
    if "practice" in seeds and (version < 2 or not _whole(seeds["practice"])):
        raise KeyLogError(path, 1, "header field seeds.practice must be a whole number >= 0 (the "
                                   f"practice episode's task seed, version 2), got {seeds['practice']!r}")


def _whole(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


class _NonFinite(ValueError):
    pass


def _no_constant(name: str) -> float:
    """json.loads hook: NaN, Infinity and -Infinity are not JSON numbers; refuse them."""
    raise _NonFinite(f"{name} is not a number a key log may hold (finite numbers only)")


def _float(v: int | float) -> float:
    try:
        return float(v)
    except OverflowError:
        return math.inf


def _check_fields(path: Path, n: int, obj: dict, version: int, kept: list[KeyEvent]) -> None:
    """Every field there with its type; version 2's optional fields only in version 2."""
    for k in _EVENT_TYPES:
        if k not in obj:
            raise KeyLogError(path, n, f"the event lacks field {k!r}", kept)
    optional = _OPTIONAL_TYPES if version >= 2 else {}
    for k, v in obj.items():
        types = _EVENT_TYPES.get(k) or optional.get(k)
        if types is None:
            continue
        if not isinstance(v, types) or (isinstance(v, bool) and bool not in types):
            raise KeyLogError(path, n, f"field {k!r} has the wrong type ({v!r})", kept)
    extra = sorted(obj.keys() - _EVENT_TYPES.keys() - optional.keys())
    if extra:
        raise KeyLogError(path, n, f"unknown event field(s) {', '.join(extra)}", kept)
    if (obj["symbol"] is None) != (obj["rt"] is None):
        raise KeyLogError(path, n, "an accepted press needs both symbol and rt, a refused one neither",
                          kept)
    if obj["symbol"] is None and optional.keys() & obj.keys():
        raise KeyLogError(path, n, "server_rt and via belong to an accepted press only", kept)
    if obj.get("via", "key") not in VIA:
        raise KeyLogError(path, n, f"field 'via' is {obj['via']!r}, expected one of {list(VIA)}", kept)


def _seconds(path: Path, n: int, name: str, v: Any, kept: list[KeyEvent]) -> None:
    """A response time: a finite number of seconds within 0..MAX_RT (None: not given)."""
    if v is None:
        return
    if v < 0:
        raise KeyLogError(path, n, f"{name} {v} is negative", kept)
    if not _float(v) <= MAX_RT:
        raise KeyLogError(path, n, f"{name} {v!r} is not a finite number of seconds up to {MAX_RT:g}",
                          kept)


def _parse_event(path: Path, n: int, obj: Any, kept: list[KeyEvent], version: int) -> KeyEvent:
    if not isinstance(obj, dict):
        raise KeyLogError(path, n, "the event is not a JSON object", kept)
    _check_fields(path, n, obj, version, kept)
    if not math.isfinite(_float(obj["t"])) or obj["t"] < 0:
        raise KeyLogError(path, n, f"time t = {obj['t']!r} must be a finite number of seconds >= 0",
                          kept)
    lowest = {"episode": PRACTICE_EPISODE if version >= 2 else 0, "step": 0}
    for k, low in lowest.items():
        if obj[k] < low:
            raise KeyLogError(path, n, f"field {k!r} is negative ({obj[k]})" if low == 0 else
                              f"field {k!r} is {obj[k]} (-1, the practice episode, is the lowest)", kept)
    _seconds(path, n, "response time", obj["rt"], kept)
    _seconds(path, n, "server response time", obj.get("server_rt"), kept)
    opt = {k: (float(obj[k]) if k == "server_rt" else obj[k]) for k in OPTIONAL_EVENT_FIELDS if k in obj}
    return KeyEvent(t=float(obj["t"]), episode=obj["episode"], step=obj["step"], query=obj["query"],
                    key=obj["key"], symbol=obj["symbol"],
                    rt=None if obj["rt"] is None else float(obj["rt"]), line=n, **opt)


def read_keylog(path: str | os.PathLike[str], *, tolerate_truncation: bool = False) -> KeyLog:
    """Read and validate a key log.

    A last line cut short (no newline, not valid JSON) raises :class:`KeyLogError` whose ``kept``
    holds every answer before it; with ``tolerate_truncation`` the log is returned instead, with
    that error in ``KeyLog.truncated``. Any other problem always raises.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise KeyLogError(path, None, f"cannot be read ({err.strerror})") from err
    if not raw:
        raise KeyLogError(path, 1, "the file is empty (no header)")
    lines = raw.split(b"\n")
    complete = raw.endswith(b"\n")
    if complete:
        lines = lines[:-1]
    events: list[KeyEvent] = []
    header: KeyLogHeader | None = None
    truncated: KeyLogError | None = None
    last_t = float("-inf")
    for i, bline in enumerate(lines):
        n = i + 1
        is_last_partial = (not complete) and i == len(lines) - 1
        try:
            obj = json.loads(bline.decode("utf-8"), parse_constant=_no_constant)
        except _NonFinite as err:
            raise KeyLogError(path, n, str(err), events) from err
        except (UnicodeDecodeError, ValueError, RecursionError) as err:
            if is_last_partial and n > 1:
                kept = [e for e in events if e.accepted]
                truncated = KeyLogError(
                    path, n, f"the last line is truncated (session cut short?); the {len(kept)} "
                             f"answer(s) before it are kept" + _last_answer(kept), kept)
                break
            raise KeyLogError(path, n, f"not valid JSON ({err})", events) from err
        if n == 1:
            header = _parse_header(path, obj)
            continue
        assert header is not None
        ev = _parse_event(path, n, obj, events, header.version)
        if ev.practice and "practice" not in header.seeds:
            raise KeyLogError(path, n, "field 'episode' is -1 (the practice episode) but the header "
                                       "records none (no seeds.practice)", events)
        if ev.t < last_t:
            raise KeyLogError(path, n, f"time {ev.t} is earlier than the previous line's {last_t} "
                                       "(times out of order)", events)
        last_t = ev.t
        events.append(ev)
    assert header is not None
    if truncated is not None and not tolerate_truncation:
        raise truncated
    return KeyLog(path=path, header=header, events=events, truncated=truncated)


def _last_answer(kept: list[KeyEvent]) -> str:
    if not kept:
        return ""
    e = kept[-1]
    return f", the last for episode {e.episode} step {e.step}"
