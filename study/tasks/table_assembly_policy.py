"""The scripted Table-Assembly robot of the study sessions: ask "where", move the table towards the
answer and push it down once it is aligned. An answer describes the world before the robot's
move in the step it was asked, so the policy shifts what it heard by its own last move."""

from __future__ import annotations

from study.tasks.robot import CANNOT_SEE, NONE, HasMessage, RobotPolicy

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
