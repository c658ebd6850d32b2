"""What a participant is handed and what it gives back. Imports nothing from `study`.

The task builds a :class:`QueryPrompt` for the human seat: the robot's query, the answer options
(each with its key and the coarser answers it can be reduced to) and the honest answer a person in
that seat would give from what is visible there.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

NOTHING = "nothing"  # the answer that carries no information
CANNOT_SEE = "cannot_see"  # the honest answer of a seat that cannot see what is asked about


@dataclass(frozen=True)
class AnswerOption:
    """One answer the participant may give."""

    symbol: str  # vocabulary symbol, e.g. "colour:brown"
    label: str  # what a person reads, e.g. "brown"
    key: str  # the single keyboard key for it, e.g. "b"
    coarser: tuple[str, ...] = ()  # symbols of less specific answers, most specific first


@dataclass(frozen=True)
class QueryPrompt:
    """The robot's query as the participant's seat sees it."""

    task: str
    episode: int
    step: int
    query: str  # vocabulary symbol of the query, e.g. "colour"
    text: str  # the robot's question in words
    options: tuple[AnswerOption, ...]
    honest_answer: str  # the symbol a truthful person in this seat gives (may be "cannot_see")
    frame: np.ndarray | None = field(default=None, compare=False)  # the seat's ego view, HxWx3 uint8

    def option(self, symbol: str) -> AnswerOption:
        for o in self.options:
            if o.symbol == symbol:
                return o
        raise KeyError(f"{symbol!r} is not an answer option of query {self.query!r}")

    def option_for_key(self, key: str) -> AnswerOption | None:
        """The option bound to ``key``, or None when no option is."""
        for o in self.options:
            if o.key == key:
                return o
        return None

    def key_map(self) -> str:
        """The key map as a person reads it, e.g. ``[b] brown   [w] white   [n] nothing``."""
        return "   ".join(f"[{o.key}] {o.label}" for o in self.options)


@dataclass(frozen=True)
class Response:
    """A participant's answer and how long it took (seconds)."""

    symbol: str
    response_time: float


class Participant(ABC):
    """A stand-in for a study participant."""

    participant_id: str

    @abstractmethod
    def answer(self, prompt: QueryPrompt) -> Response:
        """Answer the robot's query."""

    def robot_did(self, action: str, done: bool) -> None:  # noqa: B027 - optional hook
        """Told the robot's action at each step, once the world has stepped (``done``: the episode
        ended with it); a live participant says what the robot did. Default: nothing."""

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release files or terminals; default does nothing."""


#: verbs a robot action may start with (``push_down``: "pushes down"); an action whose first word
#: is not one but whose last word is a direction moves something (``table_left``)
VERBS = ("fetch", "push", "pull", "move", "swap", "switch", "assemble", "pick", "place", "put",
         "turn", "lift", "lower", "open", "close", "give", "take", "point", "hand", "grasp", "drop")
DIRECTIONS = ("left", "right", "up", "down", "front", "behind", "forward", "back")


def _third_person(verb: str) -> str:
    return verb + ("es" if verb.endswith(("s", "sh", "ch", "x", "z")) else "s")


def describe_action(action: str) -> str:
    """A robot action in words, for a person: ``fetch:brown_cabinet`` -> "The robot fetches the
    brown cabinet.", ``table_left`` -> "The robot moves the table left.", ``idle`` -> "The robot
    waits." Read from the action's symbol alone (no task is named here)."""
    if action in ("idle", "none", ""):
        return "The robot waits."
    verb, _, thing = action.partition(":")
    if thing:
        return f"The robot {_third_person(verb.replace('_', ' '))} the {thing.replace('_', ' ')}."
    words = action.split("_")
    if words[0] in VERBS:
        rest = " ".join(words[1:])
        obj = f" {rest}" if not rest or rest in DIRECTIONS else f" the {rest}"
        return f"The robot {_third_person(words[0])}{obj.rstrip()}."
    if len(words) > 1 and words[-1] in DIRECTIONS:
        return f"The robot moves the {' '.join(words[:-1])} {words[-1]}."
    return f"The robot's action: {' '.join(words)}."
