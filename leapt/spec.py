"""Modality descriptions: how a task tells the model library what its data looks like.

`leapt` builds its networks from a list of :class:`ModalitySpec`; it never sees MuJoCo.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Literal

Kind = Literal["image", "vector", "index"]

#: Roles a modality can play.
#:  ego          robot ego observation fed to the inference network (image or vector)
#:  complete     task-complete (world) observation, training only
#:  pose         the robot's own pose (input to d_chi in training)
#:  other_pose   the human's pose (input to d_chi at test)
#:  scene        scene state the robot knows but the task-complete view does not show (Table-Assembly:
#:               where it holds the table); d_chi's input beside the pose, in training and at test
#:  other_ego    the human's ego image (evaluation only, never a model input)
#:  message      the answer the robot received (one-hot)
#:  query        the robot's own query (one-hot)
#:  action       the robot's previous action (one-hot)
#:  label        integer class label for evaluation classifiers
#:  truth        exact Bayes-rational belief (a distribution over label classes)
Role = Literal[
    "ego", "complete", "pose", "other_pose", "scene", "other_ego", "message", "query", "action", "label", "truth"
]
ROLES: tuple[str, ...] = Role.__args__  # type: ignore[attr-defined]


@dataclass(frozen=True)
class ModalitySpec:
    """One array per step: its name, kind, per-step shape and role."""

    name: str
    kind: Kind
    shape: tuple[int, ...]
    role: Role

    def to_dict(self) -> dict:
        d = asdict(self)
        d["shape"] = list(self.shape)
        return d

    @staticmethod
    def from_dict(d: dict) -> ModalitySpec:
        if d.get("role") not in ROLES:
            raise ValueError(f"unknown modality role {d.get('role')!r}; expected one of {ROLES}")
        return ModalitySpec(name=d["name"], kind=d["kind"], shape=tuple(d["shape"]), role=d["role"])


def by_role(specs: list[ModalitySpec], role: str) -> list[ModalitySpec]:
    """The specs playing `role`, in declaration order."""
    return [s for s in specs if s.role == role]
