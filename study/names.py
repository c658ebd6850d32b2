"""The names and colours of the project's methods and tasks, declared once.

Every writer (Rerun recordings, evaluation figures, the report) takes a method's display name and
colour from here, so LEAPT-Transformer is the same orange everywhere.
"""

from __future__ import annotations

METHODS: tuple[str, ...] = ("leapt_transformer", "leapt_gru", "baseline_s", "baseline_d")
TASKS: tuple[str, ...] = ("fetch_tool", "table_assembly", "false_belief")  # the simulated tasks
STUDY_TASKS: tuple[str, ...] = ("fetch_tool", "table_assembly")  # the two human-study tasks

DISPLAY: dict[str, str] = {
    "leapt_transformer": "LEAPT-Transformer", "leapt_gru": "LEAPT-GRU",
    "baseline_s": "Baseline-S", "baseline_d": "Baseline-D",
    "fetch_tool": "Fetch-Tool", "table_assembly": "Table-Assembly", "false_belief": "False-Belief",
    "human_belief_kl": "human-belief KL", "robot_belief_kl": "robot-belief KL",
}

#: RGB per method: the LEAPT models in oranges, the baselines in blues.
METHOD_RGB: dict[str, tuple[int, int, int]] = {
    "leapt_transformer": (230, 85, 13),
    "leapt_gru": (253, 174, 107),
    "baseline_s": (49, 130, 189),
    "baseline_d": (158, 202, 225),
}
#: The `method` of result rows that measure the robot's behaviour (query policies), not a belief.
ROBOT_ROWS = "robot"

#: For anything else plotted side by side (policy conditions, methods not in the paper).
PALETTE_RGB: tuple[tuple[int, int, int], ...] = ((117, 107, 177), (49, 163, 84), (222, 45, 38), (99, 99, 99))


def rgb(name: str, index: int = 0) -> tuple[int, int, int]:
    """The colour of a method, or the `index`-th palette colour for any other series."""
    return METHOD_RGB.get(name, PALETTE_RGB[index % len(PALETTE_RGB)])


def hex_colour(name: str, index: int = 0) -> str:
    """:func:`rgb` as a matplotlib hex string."""
    return "#{:02x}{:02x}{:02x}".format(*rgb(name, index))
