"""Fetch-Tool's tools and dialogue: the six tools by colour and type, what each answer says about
the tool, and the task's vocabulary."""

from __future__ import annotations

import numpy as np

from study.tasks.vocab import Vocab

TOOLS = ("brown_cabinet", "white_cabinet", "brown_table", "white_table", "red_machine", "blue_machine")
TYPES = ("cabinet", "table", "machine")
COLOURS = ("brown", "white", "red", "blue")
TOOL_KEYS = dict(zip(TOOLS, "123456", strict=True))


def tool_type(tool: str) -> str:
    return tool.split("_")[1]


def tool_colour(tool: str) -> str:
    return tool.split("_")[0]


def answer_tools(answer: str) -> set[str] | None:
    """The tools an answer is true of (None: the answer says nothing about the tool)."""
    kind, _, value = answer.partition(":")
    if kind == "tool":
        return {t for t in TOOLS if t == value}
    if kind == "type":
        return {t for t in TOOLS if tool_type(t) == value}
    if kind == "colour":
        return {t for t in TOOLS if tool_colour(t) == value}
    return None


def consistent_tools(answer: str) -> np.ndarray:
    """Mask over TOOLS of the tools an answer is true of ("nothing" rules nothing out)."""
    fits = answer_tools(answer)
    return np.array([fits is None or t in fits for t in TOOLS])


def vocabulary() -> Vocab:
    """The queries and answers of Fetch-Tool."""
    answers = ("nothing",) + tuple(f"tool:{t}" for t in TOOLS) + tuple(f"type:{t}" for t in TYPES) + tuple(
        f"colour:{c}" for c in COLOURS
    )
    label = {"nothing": "nothing / don't know"}
    label.update({f"tool:{t}": t.replace("_", " ") for t in TOOLS})
    label.update({f"type:{t}": t for t in TYPES})
    label.update({f"colour:{c}": c for c in COLOURS})
    keys = {"nothing": "n", **{f"tool:{t}": k for t, k in TOOL_KEYS.items()}}
    keys.update({"type:cabinet": "c", "type:table": "t", "type:machine": "m"})
    keys.update({"colour:brown": "b", "colour:white": "w", "colour:red": "r", "colour:blue": "u"})
    types = tuple(f"type:{t}" for t in TYPES)
    colours = tuple(f"colour:{c}" for c in COLOURS)
    return Vocab(
        queries=("none", "which", "type", "colour"),
        answers=answers,
        query_text={
            "none": "(the robot says nothing)",
            "which": "Which tool do you see on the screen?",
            "type": "What type of tool is on the screen?",
            "colour": "What colour is the tool on the screen?",
        },
        answer_label=label,
        keys=keys,
        # A person asked "which" may answer less specifically; the options allow it.
        options={"none": ("nothing",), "which": answers, "type": ("nothing",) + types, "colour": ("nothing",) + colours},
        coarser={f"tool:{t}": (f"type:{tool_type(t)}", f"colour:{tool_colour(t)}") for t in TOOLS},
    )
