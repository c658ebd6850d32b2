"""What a task hands out: the ground truth of a step, a step itself, the plans of a training and
of an evaluation episode, and what the evaluation's qualitative figures show of it."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Truth:
    """Ground truth at one step: state, visibility and the exact Bayes-rational beliefs."""

    state: dict
    visible: dict[str, bool]  # can the robot / the human see the hidden thing now
    classes: list[str]  # label classes the beliefs are over
    label: int  # index of the true class
    robot_belief: np.ndarray
    human_belief: np.ndarray
    fine: dict = field(default_factory=dict)  # finer-grained beliefs where the task has them


@dataclass
class CollectionPlan:
    """One training episode: its kind, reset options and ``act(step) -> (action, query, answer)``
    (answer None: the honest answer)."""

    kind: str
    options: dict
    act: Callable[[Step], tuple[str, str, str | None]]


@dataclass
class TestPlan:
    """One evaluation episode under the paper's test condition (study.evaluation.plans): its reset
    options, the hidden state they set and how the robot acts (`Task.test_actor`)."""

    condition: str
    reset_seed: int
    options: dict
    hypothesis_key: str  # the reset option that sets the hidden state
    hypotheses: list
    swap_at: int | None = None  # False-Belief: the step at which the robot swaps the boxes
    hidden: str = ""  # the hidden-state cell of the task's test block, as a reader names it


@dataclass
class Step:
    """Everything the world gives at one step."""

    t: int
    images: dict[str, np.ndarray]
    poses: dict[str, np.ndarray]
    message: str  # answer the robot received at this step
    query: str  # the robot's own query at this step
    robot_action: str
    truth: Truth
    done: bool = False


@dataclass(frozen=True)
class EvaluationFigures:
    """A task's qualitative figures in the evaluation (`study.evaluation.figures`): the 2-D PCA of
    the simulated human's belief latents, coloured by how much the human has been told by each
    step, and the sample sheet of one episode. A task without one gets neither."""

    title: str  #: the PCA figure's title
    levels: dict[int, str]  #: step -> the information the dialogue has given by then (the PCA's colours)
    sheet_hidden: str  #: the hidden-state cell (`TestPlan.hidden`) of the sample sheet's episode: its first
