"""The names and colours of the project's methods and measures, declared once.

Every writer (Rerun recordings, evaluation figures, the report) takes a method's display name and
colour from here, so LEAPT-Transformer is the same orange everywhere. Tasks declare their own
display name and colour (`study.tasks`: the registry names them); :func:`display` serves both.
"""

from __future__ import annotations

from leapt import config
from study.tasks import REGISTRY, task_class

METHODS: tuple[str, ...] = config.METHODS
DISPLAY: dict[str, str] = {
    "leapt_transformer": "LEAPT-Transformer", "leapt_gru": "LEAPT-GRU",
    "baseline_s": "Baseline-S", "baseline_d": "Baseline-D",
    "human_belief_kl": "human-belief KL", "robot_belief_kl": "robot-belief KL",
}


def display(name: str) -> str:
    """The display name of a method, measure or registered task (`name` itself for anything else)."""
    if name in DISPLAY:
        return DISPLAY[name]
    return task_class(name).display_name if name in REGISTRY else name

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
    """The colour of a method or a registered task, or the `index`-th palette colour for any other
    series."""
    if name in METHOD_RGB:
        return METHOD_RGB[name]
    if name in REGISTRY:
        return task_class(name).colour
    return PALETTE_RGB[index % len(PALETTE_RGB)]


def hex_colour(name: str, index: int = 0) -> str:
    """:func:`rgb` as a matplotlib hex string."""
    return "#{:02x}{:02x}{:02x}".format(*rgb(name, index))
