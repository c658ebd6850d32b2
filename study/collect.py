"""Random-action datasets from the robot's side, in the paper's sizes.

Each episode: task-specific randomised start (roles swapped, agent poses), then random robot
actions and queries with honest answers. Stored with `leapt.dataset_io` (loadable without MuJoCo).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from tqdm import tqdm

from leapt.dataset_io import Dataset, save_dataset
from leapt.train import code_version
from study.tasks import make_task

#: The paper's dataset sizes: (episodes, T).
DEFAULT_EPISODES = {"fetch_tool": 100, "table_assembly": 300, "false_belief": 30}


def episode_seed(seed: int, episode: int) -> int:
    """Independent, reproducible seed of one episode."""
    return int(np.random.SeedSequence([seed, episode]).generate_state(1)[0])


def collect_arrays(task_name: str, episodes: int, seed: int, progress: bool = True) -> Dataset:
    """Roll out `episodes` random-action episodes of `task_name` and stack their arrays."""
    task = make_task(task_name)
    specs = task.modality_specs()
    per_episode: list[dict[str, np.ndarray]] = []
    for e in tqdm(range(episodes), desc=f"collect {task_name}", unit="ep", disable=not progress):
        rng = np.random.default_rng(episode_seed(seed, e))
        step = task.reset(int(rng.integers(2**31)), **task.collection_options(rng))
        steps = [task.step_arrays(step)]
        for _ in range(task.T - 1):
            action, query = task.random_action(rng)
            steps.append(task.step_arrays(task.step(action, query)))
        per_episode.append({k: np.stack([s[k] for s in steps]) for k in steps[0]})
    task.close()
    arrays = {s.name: np.stack([ep[s.name] for ep in per_episode]) for s in specs}
    manifest = {
        "task": task_name,
        "seed": seed,
        "code_version": code_version(),
        "label_classes": list(task.label_classes),
        "queries": list(task.vocab.queries),
        "answers": list(task.vocab.answers),
        "robot_actions": list(task.robot_actions),
    }
    return Dataset(specs, arrays, manifest)


def collect_dataset(task_name: str, episodes: int | None = None, seed: int = 0,
                    out_dir: str | Path | None = None, progress: bool = True) -> Path:
    """Collect and save a dataset; defaults: the paper's size, `data/<task>`."""
    n = DEFAULT_EPISODES[task_name] if episodes is None else episodes
    out = Path(out_dir) if out_dir is not None else Path("data") / task_name
    return save_dataset(collect_arrays(task_name, n, seed, progress), out)
