"""The names and colours of the project's methods and measures, declared once.

Every writer (Rerun recordings, evaluation figures, the report) takes a method's display name and
colour from here, so LEAPT-Transformer is the same orange everywhere. The methods declare theirs
in their registry entries (`leapt.methods.REGISTRY`: `display`, `rgb`), the tasks theirs in their
classes (`study.tasks`: the registry names them); :data:`DISPLAY`, :data:`METHOD_RGB` and
:func:`display` are live views of both registries.
"""

from __future__ import annotations

from collections import ChainMap
from collections.abc import Mapping

from leapt import methods
from study.tasks import REGISTRY, task_class

METHODS = methods.METHODS  #: every registered method (a live view of the registry)
METHOD_DISPLAY: Mapping[str, str] = methods.Attribute("display")  #: display name per method (the registry's)
MEASURE_DISPLAY: dict[str, str] = {"human_belief_kl": "human-belief KL", "robot_belief_kl": "robot-belief KL"}
DISPLAY: Mapping[str, str] = ChainMap(MEASURE_DISPLAY, METHOD_DISPLAY)  #: display name per method and measure


def display(name: str) -> str:
    """The display name of a method, measure or registered task (`name` itself for anything else)."""
    if name in DISPLAY:
        return DISPLAY[name]
    return task_class(name).display_name if name in REGISTRY else name

#: RGB per method, from the registry: four clearly different hues of the Okabe-Ito palette (LEAPT
#: warm, the baselines cool; `leapt.methods.REGISTRY` says why).
METHOD_RGB: Mapping[str, tuple[int, int, int]] = methods.Attribute("rgb")
#: The ground truth (the exact Bayes-rational beliefs) beside the methods: a neutral grey.
TRUTH_RGB: tuple[int, int, int] = (150, 150, 150)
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


def hex_of(colour: tuple[int, int, int]) -> str:
    """An RGB triple as a matplotlib hex string."""
    return "#{:02x}{:02x}{:02x}".format(*colour)


def hex_colour(name: str, index: int = 0) -> str:
    """:func:`rgb` as a matplotlib hex string."""
    return hex_of(rgb(name, index))


METHOD_HEX: Mapping[str, str] = methods.Attribute("rgb", hex_of)  #: :data:`METHOD_RGB` as hex strings
