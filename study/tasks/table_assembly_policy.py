"""The scripted Table-Assembly robot of the study sessions: ask "where", move the table towards the
answer and push it down once it is aligned. An answer describes the world before the robot's
move in the step it was asked, so the policy shifts what it heard by its own last move."""

from __future__ import annotations

from study.tasks.robot import CANNOT_SEE, NONE, HasMessage, RobotPolicy
from study.tasks.table_assembly_scene import BIN_CLASSES, GRID, HOLE_VALUES, TABLE_LIMIT, d_bin

# The robot reasons on the grid: k = d / GRID, with d = hole_x - table_x.
K_MAX = int(round((float(abs(HOLE_VALUES).max()) + TABLE_LIMIT) / GRID))  # the hole range plus the robot's reach
SHIFT = {"table_right": -1, "table_left": +1}  # moving the table +x lowers d by one grid step


def answer_values(answer: str) -> set[int] | None:
    """Grid values k consistent with one Table-Assembly answer (None: no information): those whose
    offset the task's answer bins (`d_bin`) name so."""
    if answer not in BIN_CLASSES:
        return None
    return {k for k in range(-K_MAX, K_MAX + 1) if d_bin(round(k * GRID, 4)) == answer}


def _seated(step: HasMessage) -> bool | None:
    """Whether the robot sees its table seated (it drops in the robot's own view); None where the
    step does not say (a bare message)."""
    truth = getattr(step, "truth", None)
    return None if truth is None else bool(truth.state["assembled"])


class TableAssemblyPolicy(RobotPolicy):
    """Ask "where" each step; move the table one 0.04 step toward the hole; push down when aligned.

    The robot keeps the set of grid offsets consistent with the latest answer, shifted by its own
    moves since the query was asked. It moves while every offset lies on one side, pushes down
    once the only offset is 0, and idles (asking again) when it cannot tell or the participant
    cannot see. After pushing down it idles, or asks again if the table did not seat.
    """

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.possible: set[int] = set(range(-K_MAX, K_MAX + 1))
        self.pushed = False
        self._last_shift = 0

    def act(self, step: HasMessage) -> tuple[str, str]:
        if self.pushed:
            if _seated(step) is not False:
                return "idle", NONE
            # the push (at the one offset believed, 0) did not seat the table: the hole is
            # anywhere else, as the task's truth says, so ask again
            self.pushed = False
            self.possible = set(range(-K_MAX, K_MAX + 1)) - {0}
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
