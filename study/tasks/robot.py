"""The robot's side of a study session: the policy interface (each task's own policies live with the
task: `study.tasks.fetch_tool_policy`, `study.tasks.table_assembly_policy`).

The same policy runs for every method (the methods only infer; they never steer the robot), so the
dialogue depends on the participant's answers and nothing else. A policy reads only what the robot
receives (``step.message``, the answer to its previous query) and its own memory.

An answer describes the world *before* the action taken in the step the query was asked (see
``study/tasks/base.py``), so the Table-Assembly policy shifts what it heard by its own last move.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Protocol

NOTHING, CANNOT_SEE, NONE = "nothing", "cannot_see", "none"


class HasMessage(Protocol):
    message: str


class RobotPolicy(ABC):
    """A robot policy: ``reset()`` at each episode, then ``act(step) -> (robot_action, query)``."""

    def reset(self) -> None:  # noqa: B027 - a policy without memory has nothing to forget
        """Forget the previous episode."""

    @abstractmethod
    def act(self, step: HasMessage) -> tuple[str, str]:
        """The robot's action and query for the next step, given the step it just received."""
