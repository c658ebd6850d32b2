"""Trajectory batching: whole episodes only (a batch never crosses an episode boundary), with
held-out episodes for validation."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import torch
from torch import Tensor

from leapt.dataset_io import Dataset, DatasetError
from leapt.models.base import INPUT_ROLES
from leapt.spec import ModalitySpec

TRAIN_ROLES = (*INPUT_ROLES, "complete", "scene")  # what any model or d_chi reads in training


def roles_read(method: str) -> tuple[str, ...]:
    """The training roles one model reads: a world model never reads the scene state (so adding
    a scene modality to a task leaves its world models current); d_chi does."""
    return TRAIN_ROLES if method == "perspective" else tuple(r for r in TRAIN_ROLES if r != "scene")


def split_episodes(episodes: int, val_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A seeded split of episode indices into (train, validation); at least one of each when
    there are two or more episodes."""
    perm = np.random.default_rng(seed).permutation(episodes)
    n_val = int(round(episodes * val_fraction))
    if episodes >= 2:
        n_val = min(max(n_val, 1), episodes - 1)
    else:
        n_val = 0
    return np.sort(perm[n_val:]), np.sort(perm[:n_val])


def check_specs(ds: Dataset, expected: list[ModalitySpec], where: str) -> None:
    """Raise :class:`DatasetError` naming ``where`` when the dataset's training modalities differ
    from ``expected`` (name, kind, shape or role)."""
    have = {s.name: s for s in ds.specs if s.role in TRAIN_ROLES}
    want = {s.name: s for s in expected if s.role in TRAIN_ROLES}
    if set(have) != set(want):
        raise DatasetError(
            f"{where}: dataset modalities {sorted(have)} do not match the model's {sorted(want)} "
            f"(missing {sorted(set(want) - set(have))}, extra {sorted(set(have) - set(want))})"
        )
    for name, s in want.items():
        if have[name] != s:
            raise DatasetError(f"{where}: modality {name!r} is {have[name]}, the model expects {s}")


def to_batch(ds: Dataset, idx: np.ndarray, names: list[str] | None = None) -> dict[str, Tensor]:
    """Episodes ``idx`` of ``ds`` as tensors ``[B, T, *shape]`` (training roles only)."""
    keep = names or [s.name for s in ds.specs if s.role in TRAIN_ROLES]
    return {k: torch.from_numpy(np.ascontiguousarray(ds.arrays[k][idx])) for k in keep}


class EpisodeBatches:
    """Shuffled whole-episode batches, one pass per epoch, seeded."""

    def __init__(self, ds: Dataset, episodes: np.ndarray, batch_size: int, seed: int):
        if len(episodes) == 0:
            raise DatasetError("no training episodes")
        self.ds, self.episodes, self.batch_size = ds, np.asarray(episodes), batch_size
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return -(-len(self.episodes) // self.batch_size)

    def epoch(self) -> Iterator[dict[str, Tensor]]:
        order = self.rng.permutation(self.episodes)
        for i in range(0, len(order), self.batch_size):
            yield to_batch(self.ds, np.sort(order[i : i + self.batch_size]))
