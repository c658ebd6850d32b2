"""Table-Assembly's geometry and vocabulary: the grid of hole and table positions, the answer
bins of d = hole_x - table_x, the task-complete view's markers and the dialogue's words."""

from __future__ import annotations

import functools

import numpy as np

from study.tasks.vocab import Vocab

GRID = 0.04  # table and hole positions lie on this grid
HOLE_VALUES = np.round(np.arange(-6, 7) * GRID, 4)  # 13 hole positions, -0.24 .. 0.24
TABLE_LIMIT = 0.36  # the robot's reach: |table_x| <= 0.36
BINS = (("aligned", 0.0, 0.02), ("small", 0.02, 0.08), ("medium", 0.08, 0.16), ("large", 0.16, np.inf))
BIN_CLASSES = ("left_large", "left_medium", "left_small", "aligned", "right_small", "right_medium", "right_large")
TABLE_Z, SEATED_Z, BASE_TOP = 0.68, 0.6, 0.3
MARKER_Z = 0.8  # height of the world-view markers (above the backdrop at MARKER_Z - 0.1)
AGENT_Y = {"robot": 0.8, "human": -0.8}  # far and near side; `swap_sides` exchanges them
AGENT_Z_RANGE = (0.38, 1.35)
AGENT_X_RANGE = (-0.45, 0.45)
MOVE = 0.0667  # agent move step in data collection
# The socket's half sizes: 10 cm wide and 10 cm tall, so that from a low seat it spans ~8 px of the
# 64-px ego view (at 7 x 5 cm, 3-4 px, d_chi's renders lost it and read every low view as aligned).
SOCKET = (0.05, 0.05, 0.05)
EGO_FOVY = 38  # degrees; narrower than the other tasks' 55 so that the gap under the table, where
# the answer bins differ by a few centimetres, fills the 64-px view


def d_bin(d: float) -> str:
    """The answer symbol for relative distance d (right means the table must move +x)."""
    mag = abs(d)
    for name, lo, hi in BINS:
        if lo <= mag + 1e-9 < hi:
            if name == "aligned":
                return "aligned"
            return f"{'right' if d > 0 else 'left'}_{name}"
    raise ValueError(f"distance {d} outside every bin")


def marker_x(d: float) -> float:
    """How far right of the peg marker the task-complete view draws the hole marker for offset d.

    A monotone map of the grid offset k = d / GRID that puts neighbouring answer bins 3.5-8 px
    apart in the 64-px view (d itself put them 2.8 px apart and blurred samples split between
    neighbours); offsets in the "large" bin are compressed, their bin is what is asked."""
    k = int(round(abs(d) / GRID))
    x = {0: 0.0, 1: 0.11, 2: 0.2, 3: 0.25}.get(k, 0.32 + 0.006 * (k - 4))
    return float(np.sign(d) * x)


def vocabulary() -> Vocab:
    """The queries and answers of Table-Assembly."""
    answers = ("nothing", "cannot_see", "aligned", "left_small", "left_medium", "left_large",
               "right_small", "right_medium", "right_large")
    label = {"nothing": "nothing", "cannot_see": "I cannot see the hole", "aligned": "aligned: push down"}
    for side in ("left", "right"):
        for mag, rng in (("small", "2-8 cm"), ("medium", "8-16 cm"), ("large", "16 cm or more")):
            label[f"{side}_{mag}"] = f"move {side}, {mag} ({rng})"
    keys = {"nothing": "n", "cannot_see": "x", "aligned": "a", "left_small": "q", "left_medium": "w",
            "left_large": "e", "right_small": "p", "right_medium": "o", "right_large": "i"}
    return Vocab(
        queries=("none", "where"),
        answers=answers,
        query_text={"none": "(the robot says nothing)", "where": "Where is the hole relative to the peg?"},
        answer_label=label,
        keys=keys,
        options={"none": ("nothing",), "where": answers[1:]},
        # Coarser: a person may only say the hole is off to one side, i.e. the smallest bin.
        coarser={f"{s}_{m}": (f"{s}_small",) for s in ("left", "right") for m in ("medium", "large")},
    )


@functools.cache
def table_pairs() -> dict[int, list[tuple[int, float]]]:
    """(hole index, table_x) grid pairs grouped by the bin of d they produce (built once; read
    only)."""
    n = int(round(TABLE_LIMIT / GRID))
    pairs: dict[int, list[tuple[int, float]]] = {i: [] for i in range(len(BIN_CLASSES))}
    for h, hx in enumerate(HOLE_VALUES):
        for tx in np.round(np.arange(-n, n + 1) * GRID, 4):
            pairs[BIN_CLASSES.index(d_bin(round(float(hx) - float(tx), 4)))].append((h, float(tx)))
    return pairs
