"""Training presets: how long and how to train a task's models.

The presets themselves belong to the tasks (each task declares its ``pilot`` and ``paper``
presets, ``study.tasks``): ``paper`` follows the paper's data sizes and epochs, ``pilot`` is what
the shipped models were trained with, all five models of one task within about 15 minutes on a
2-core CPU (SPEC §8). This module only defines what a preset holds, so the model library stays
free of the simulator.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

from leapt.methods import TRAINABLE

PRESETS: tuple[str, ...] = ("pilot", "paper")


@dataclass(frozen=True)
class TrainPreset:
    """How long and how to train (the model's shape is :class:`leapt.models.base.ModelConfig`)."""

    name: str
    episodes: int  #: episodes to collect when the dataset is missing
    T: int  #: the task's episode length (for reference; the dataset decides)
    epochs: int  #: passes over the training episodes, world models
    pt_epochs: int  #: passes for d_chi
    batch_size: int = 16  #: whole episodes per batch
    #: (model, batch) pairs: a world model or d_chi (``perspective``) whose batch differs from ``batch_size``
    method_batch: tuple[tuple[str, int], ...] = ()
    lr: float = 6e-4
    #: "constant", or "cosine": the rate falls from ``lr`` to 0 over the run along a half cosine
    lr_schedule: str = "constant"
    grad_clip: float = 100.0
    val_fraction: float = 0.1  #: held-out episodes
    ckpt_every: int = 10  #: epochs between checkpoints (and validation)
    bf16: bool = True  #: autocast convs to bf16 where the CPU has it natively; losses stay fp32

    def __post_init__(self) -> None:
        # a misspelt name would otherwise train silently with batch_size
        models = list(TRAINABLE)
        unknown = [m for m, _ in self.method_batch if m not in models]
        if unknown:
            raise ValueError(f"preset {self.name!r}: method_batch names {unknown}; expected some of {models}")

    def to_dict(self) -> dict:
        return asdict(self)

    def for_method(self, method: str) -> TrainPreset:
        """The settings one model (a method or ``perspective``) trains with: its batch from
        ``method_batch`` where it is named there."""
        batch = dict(self.method_batch).get(method)
        return self if batch is None else replace(self, batch_size=batch)
