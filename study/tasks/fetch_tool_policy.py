"""The scripted Fetch-Tool robot of the study sessions: ask colour or type until one tool is left."""

from __future__ import annotations

from study.tasks.fetch_tool_vocab import answer_tools, tool_colour, tool_type
from study.tasks.robot import NONE, HasMessage, RobotPolicy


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
        fits = answer_tools(answer)
        return None if fits is None else fits & set(self.tools)

    def _splits(self, query: str) -> bool:
        if query == "which":
            return len(self.candidates) > 1
        of = tool_colour if query == "colour" else tool_type
        return len({of(t) for t in self.candidates}) > 1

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
