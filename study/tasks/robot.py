"""The robot's side of a study session: which query to ask and what to do, from the answers alone.

The same policy runs for every method (the methods only infer; they never steer the robot), so the
dialogue depends on the participant's answers and nothing else. A policy reads only what the robot
receives (``step.message``, the answer to its previous query) and its own memory.

An answer describes the world *before* the action taken in the step the query was asked (see
``study/tasks/base.py``), so the Table-Assembly policy shifts what it heard by its own last move.
"""

from __future__ import annotations

from typing import Any, Protocol

NOTHING, CANNOT_SEE, NONE = "nothing", "cannot_see", "none"


class HasMessage(Protocol):
    message: str


class RobotPolicy:
    """A robot policy: ``reset()`` at each episode, then ``act(step) -> (robot_action, query)``."""

    def reset(self) -> None:
        """Forget the previous episode."""

    def act(self, step: HasMessage) -> tuple[str, str]:  # pragma: no cover - interface
        """The robot's action and query for the next step, given the step it just received."""
        raise NotImplementedError


class FetchToolPolicy(RobotPolicy):
    """Ask colour or type (in ``order``) until the answers pin one tool, then fetch it.

    A tool is named ``<colour>_<type>``. An answer naming a tool pins it at once; "nothing" carries
    no information and the next query in ``order`` is tried; an answer that contradicts the earlier
    ones replaces them (the robot trusts the latest). After fetching, the robot idles.
    """

    def __init__(self, tools: tuple[str, ...] | list[str], order: tuple[str, ...] = ("colour", "type")) -> None:
        if not tools or not order:
            raise ValueError("FetchToolPolicy needs tools and a non-empty query order")
        bad = [q for q in order if q not in ("colour", "type", "which")]
        if bad:
            raise ValueError(f"unknown query in policy order: {bad}; use colour, type or which")
        self.tools = tuple(tools)
        self.order = tuple(order)
        self.reset()

    def reset(self) -> None:
        self.candidates = set(self.tools)
        self.fetched: str | None = None
        self._last = -1  # index in order of the last query asked

    def consistent(self, answer: str) -> set[str] | None:
        """Tools consistent with one answer (None: the answer says nothing about the tool)."""
        kind, _, value = answer.partition(":")
        if kind == "tool":
            return {t for t in self.tools if t == value}
        if kind == "colour":
            return {t for t in self.tools if t.split("_")[0] == value}
        if kind == "type":
            return {t for t in self.tools if t.split("_", 1)[1] == value}
        return None

    def _splits(self, query: str) -> bool:
        if query == "which":
            return len(self.candidates) > 1
        part = 0 if query == "colour" else 1
        return len({t.split("_", 1)[part] for t in self.candidates}) > 1

    def act(self, step: HasMessage) -> tuple[str, str]:
        if self.fetched is not None:
            return "idle", NONE
        fits = self.consistent(step.message)
        if fits is not None:
            both = self.candidates & fits
            self.candidates = both if both else fits
        if len(self.candidates) == 1:
            self.fetched = next(iter(self.candidates))
            return f"fetch:{self.fetched}", NONE
        for k in range(1, len(self.order) + 1):
            i = (self._last + k) % len(self.order)
            if self._splits(self.order[i]):
                self._last = i
                return "idle", self.order[i]
        return "idle", "which"  # unreachable with distinct tools; asking "which" is always safe


# Table-Assembly: d = hole_x - table_x on a grid of 0.04; k = d / 0.04.
GRID = 0.04
K_MAX = 15  # |d| <= 0.24 + 0.36 (hole range + the robot's reach)
BINS = {"aligned": (0, 0), "small": (1, 1), "medium": (2, 3), "large": (4, K_MAX)}
SHIFT = {"table_right": -1, "table_left": +1}  # moving the table +x lowers d by one grid step


def answer_values(answer: str) -> set[int] | None:
    """Grid values k consistent with one Table-Assembly answer (None: no information)."""
    if answer == "aligned":
        return {0}
    side, _, size = answer.partition("_")
    if side not in ("left", "right") or size not in BINS:
        return None
    lo, hi = BINS[size]
    sign = 1 if side == "right" else -1
    return {sign * k for k in range(lo, hi + 1)}


class TableAssemblyPolicy(RobotPolicy):
    """Ask "where" each step; move the table one 0.04 step toward the hole; push down when aligned.

    The robot keeps the set of grid offsets consistent with the latest answer, shifted by its own
    moves since the query was asked. It moves while every offset lies on one side, pushes down
    once the only offset is 0, and idles (asking again) when it cannot tell or the participant
    cannot see. After pushing down it idles.
    """

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.possible: set[int] = set(range(-K_MAX, K_MAX + 1))
        self.pushed = False
        self._last_shift = 0

    def act(self, step: HasMessage) -> tuple[str, str]:
        if self.pushed:
            return "idle", NONE
        heard = answer_values(step.message)
        if heard is not None:
            # the answer described the world before our last move
            self.possible = {k + self._last_shift for k in heard}
        if step.message == CANNOT_SEE or not self.possible:
            action = "idle"
        elif self.possible == {0}:
            self.pushed = True
            return "push_down", NONE
        elif min(self.possible) > 0:
            action = "table_right"
        elif max(self.possible) < 0:
            action = "table_left"
        else:
            action = "idle"
        self._last_shift = SHIFT.get(action, 0)
        self.possible = {k + self._last_shift for k in self.possible}
        return action, "where"


def make_policy(task: Any, **params: Any) -> RobotPolicy:
    """The scripted session policy for ``task`` (a Task or its name), with policy parameters
    (``policy = "scripted"`` may be given; information-gain policies: study.session.query_policy). Each
    task states its own (`Task.session_policy`)."""
    from study.tasks import task_class

    cls = task_class(task) if isinstance(task, str) else type(task)
    params = dict(params)
    policy = params.pop("policy", "scripted")
    if policy != "scripted":
        raise ValueError(f"policy {policy!r} reads a belief; build it with study.session.query_policy.session_policy")
    return cls.session_policy(**params)
