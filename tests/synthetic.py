"""A tiny synthetic dataset with the modality layout every task provides.

A 'tool' (one of ``tools``) is drawn per episode and colours a patch of the world image; the robot
image shows it only when the robot 'looks' (sometimes); the received message sometimes names the
tool. Enough structure for a model to learn, small enough for unit tests; beside it the tiny model
config and training preset the training tests use on it.
"""

from __future__ import annotations

import numpy as np

from leapt.config import ModelConfig
from leapt.dataset_io import Dataset
from leapt.presets import TrainPreset
from leapt.spec import ModalitySpec

COLOURS = np.array([[200, 40, 40], [40, 200, 40], [40, 40, 200], [200, 200, 40], [200, 40, 200], [40, 200, 200]], np.uint8)


def specs(size: int = 64, msg: int = 7, query: int = 2, action: int = 3, tools: int = 6) -> list[ModalitySpec]:
    img = (size, size, 3)
    return [
        ModalitySpec("robot_image", "image", img, "ego"),
        ModalitySpec("robot_pose", "vector", (5,), "pose"),
        ModalitySpec("human_image", "image", img, "other_ego"),
        ModalitySpec("human_pose", "vector", (5,), "other_pose"),
        ModalitySpec("world_image", "image", img, "complete"),
        ModalitySpec("message", "vector", (msg,), "message"),
        ModalitySpec("query", "vector", (query,), "query"),
        ModalitySpec("prev_action", "vector", (action,), "action"),
        ModalitySpec("label_tool", "index", (), "label"),
        ModalitySpec("robot_belief", "vector", (tools,), "truth"),
    ]


def make_dataset(episodes: int = 8, T: int = 4, size: int = 64, seed: int = 0, tools: int = 6) -> Dataset:
    """Random episodes; message index 0 is 'nothing', index 1 + k names tool k."""
    rng = np.random.default_rng(seed)
    sp = specs(size=size, tools=tools)
    E = episodes
    tool = rng.integers(0, tools, E)
    world = np.full((E, T, size, size, 3), 30, np.uint8)
    q = size // 4
    for e in range(E):
        world[e, :, q : 3 * q, q : 3 * q] = COLOURS[tool[e] % len(COLOURS)]
    look = rng.random((E, T)) < 0.3
    robot = np.full((E, T, size, size, 3), 60, np.uint8)
    robot[:, :, :, : size // 8] = 120  # a fixed landmark
    robot[look] = world[look]
    pose = rng.normal(size=(E, T, 5)).astype(np.float32)
    hpose = rng.normal(size=(E, T, 5)).astype(np.float32)
    human = world.copy()
    msg = np.zeros((E, T, 7), np.float32)
    said = rng.random((E, T)) < 0.5
    msg[..., 0] = 1.0
    for e in range(E):
        for t in range(T):
            if said[e, t]:
                msg[e, t, 0], msg[e, t, 1 + tool[e] % 6] = 0.0, 1.0
    query = np.zeros((E, T, 2), np.float32)
    query[..., 0] = 1.0
    act = np.eye(3, dtype=np.float32)[rng.integers(0, 3, (E, T))]
    belief = np.full((E, T, tools), 1.0 / tools, np.float32)
    arrays = {
        "robot_image": robot, "robot_pose": pose, "human_image": human, "human_pose": hpose,
        "world_image": world, "message": msg, "query": query, "prev_action": act,
        "label_tool": np.repeat(tool[:, None], T, 1).astype(np.int64), "robot_belief": belief,
    }
    return Dataset(sp, arrays, {"task": "synthetic", "seed": seed, "label_classes": {"label_tool": tools}})


#: a world-model config small enough to train on this dataset within a test
TINY = ModelConfig(channels=(8, 16, 16, 16), embed=32, hidden=64, s_dim=8, h_classes=8, heads=2, layers=1, max_len=8)


def tiny_preset(epochs: int, ckpt_every: int = 1, lr: float = 2e-3, lr_schedule: str = "constant") -> TrainPreset:
    """A training preset for a few steps on this dataset (4 episodes of T 3, batch 4, fp32)."""
    return TrainPreset("test", 4, 3, epochs=epochs, pt_epochs=epochs, batch_size=4, lr=lr, ckpt_every=ckpt_every,
                       bf16=False, lr_schedule=lr_schedule)
