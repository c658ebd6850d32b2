"""Training presets and per-task model settings, all in one place.

``paper`` follows the paper's data sizes and epochs (False-Belief 30 x T5, 100 epochs; Fetch-Tool
100 x T5, 400 epochs; Table-Assembly 300 x T10, 700 epochs). ``pilot`` is what the README demo
trains: all four methods plus d_chi for one task in about 10 minutes on a 2-core CPU (SPEC §8).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

from leapt.models.base import ModelConfig

TASKS: tuple[str, ...] = ("fetch_tool", "table_assembly", "false_belief")
PRESETS: tuple[str, ...] = ("pilot", "paper")


@dataclass(frozen=True)
class TrainPreset:
    """How long and how to train (the model's shape is :class:`ModelConfig`)."""

    name: str
    episodes: int  #: episodes to collect when the dataset is missing
    T: int  #: the task's episode length (for reference; the dataset decides)
    epochs: int  #: passes over the training episodes, world models
    pt_epochs: int  #: passes for d_chi
    batch_size: int = 16  #: whole episodes per batch
    lr: float = 6e-4
    grad_clip: float = 100.0
    val_fraction: float = 0.1  #: held-out episodes
    ckpt_every: int = 10  #: epochs between checkpoints (and validation)
    bf16: bool = True  #: autocast convs to bf16 (1.5x faster here, AMX); losses stay fp32

    def to_dict(self) -> dict:
        return asdict(self)


_PAPER = {
    "fetch_tool": TrainPreset("paper", 100, 5, epochs=400, pt_epochs=400, lr=3e-4, ckpt_every=20),
    "table_assembly": TrainPreset("paper", 300, 10, epochs=700, pt_epochs=200, lr=3e-4, ckpt_every=20),
    "false_belief": TrainPreset("paper", 30, 5, epochs=100, pt_epochs=100, lr=3e-4, ckpt_every=10),
}
# Pilot: data that covers the test (balanced, the session policy mixed in; study.collect sizes),
# as many steps as fit 15 minutes for all five models of a task on this 2-core CPU (SPEC §8):
# Fetch-Tool 1,700 steps, Table-Assembly 884 (T = 10 costs twice per step), False-Belief 1,350.
# Table-Assembly's d_chi gets 50 epochs (3,400 steps, ~7 min): at 10 it drew no socket and every
# low view it rendered read as "aligned" (0.74 of held-out renders right, 0.94 at 50).
_PILOT = {
    "fetch_tool": replace(_PAPER["fetch_tool"], name="pilot", episodes=1200, epochs=25, pt_epochs=20, lr=6e-4, ckpt_every=2),
    "table_assembly": replace(_PAPER["table_assembly"], name="pilot", episodes=1200, epochs=13, pt_epochs=50, lr=6e-4, ckpt_every=1),
    "false_belief": replace(_PAPER["false_belief"], name="pilot", episodes=400, epochs=60, pt_epochs=60, lr=6e-4, ckpt_every=5),
}


#: Initialisation seeds that differ from 0, per (task, method). Empty on purpose: a seed is fixed
#: before training and never chosen by its results (the science issue); variation over seeds is
#: reported instead (docs/RESULTS.md).
_TRAIN_SEEDS: dict[tuple[str, str], int] = {}


def train_seed(task: str, method: str) -> int:
    """The initialisation seed the presets train `method` on `task` with (default 0)."""
    return _TRAIN_SEEDS.get((task, method), 0)


def train_preset(task: str, name: str) -> TrainPreset:
    """The preset ``name`` (pilot|paper) for ``task``."""
    table = {"pilot": _PILOT, "paper": _PAPER}.get(name)
    if table is None:
        raise ValueError(f"unknown preset {name!r}; expected one of {', '.join(PRESETS)}")
    if task not in table:
        raise ValueError(f"unknown task {task!r}; expected one of {', '.join(TASKS)}")
    return table[task]


def model_config(task: str) -> ModelConfig:
    """Model settings per task. In False-Belief the robot's own swap moves the hidden state and a
    particle must follow it, so the h prior keeps h_{t-1} (with dropout). In Table-Assembly it
    is dropped: q(h | y) barely changes within an episode, so the prior learnt to copy h_{t-1} and,
    fed its own first sample at test, ignored later answers (probe: 3.79 with, 0.58 without;
    the table's moves reach the prior through s and a_{t-1}). Fetch-Tool never had it (SPEC §4)."""
    if task == "false_belief":
        return ModelConfig(prior_prev_h=True, h_prev_dropout=0.5)
    return ModelConfig()
