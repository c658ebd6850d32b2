"""Training datasets from the robot's side.

Each task owns how its episodes are collected (`Task.collection_plan`): the hidden state balanced
by episode index, the session's policy mixed with random actions, every test pose for both agents.
Stored with `leapt.dataset_io` (loadable without MuJoCo).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from tqdm import tqdm

from leapt.dataset_io import Dataset, save_dataset
from leapt.train import code_version
from study.tasks import Task, make_task, train_preset


def default_episodes(task_name: str) -> int:
    """The dataset size of the `pilot` preset (the task's, study.tasks), chosen by measurement
    (docs/MODELS.md): the paper's sizes cannot balance the hidden state and the dialogue (90
    Fetch-Tool training episodes held 5 white tables)."""
    return train_preset(task_name, "pilot").episodes

#: Training seeds are drawn from this stream; evaluation episodes use `SeedSequence([seed, 1000 + Task.seed_key, e])`.
COLLECT_STREAM = 0


def training_episode_seed(seed: int, episode: int) -> int:
    """Independent, reproducible seed of one episode."""
    return int(np.random.SeedSequence([seed, episode]).generate_state(1)[0])


def episode_start(task: Task, seed: int, episode: int) -> tuple[np.random.Generator, object, int]:
    """The random stream, collection plan and reset seed of training episode ``episode``."""
    rng = np.random.default_rng(training_episode_seed(seed, episode))
    plan = task.collection_plan(rng, episode)
    return rng, plan, int(rng.integers(2**31))


def collect_arrays(task_name: str, episodes: int, seed: int, progress: bool = True) -> Dataset:
    """Roll out `episodes` random-action episodes of `task_name` and stack their arrays."""
    task = make_task(task_name)
    specs = task.modality_specs()
    per_episode: list[dict[str, np.ndarray]] = []
    kinds: dict[str, int] = {}
    answered = asked = 0
    reset_seeds = []
    for e in tqdm(range(episodes), desc=f"collect {task_name}", unit="ep", disable=not progress):
        _rng, plan, reset_seed = episode_start(task, seed, e)
        kinds[plan.kind] = kinds.get(plan.kind, 0) + 1
        reset_seeds.append(reset_seed)
        step = task.reset(reset_seed, **plan.options)
        steps = [task.step_arrays(step)]
        for _ in range(task.T - 1):
            action, query, answer = plan.act(step)
            step = task.step(action, query, answer)
            asked += 1
            answered += step.message not in ("nothing", "cannot_see")
            steps.append(task.step_arrays(step))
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
        "episode_kinds": kinds,
        "answer_rate": round(answered / max(asked, 1), 4),  # informative answers per step after reset
        "reset_seeds": reset_seeds,  # tests check these are disjoint from the evaluation's
    }
    return Dataset(specs, arrays, manifest)


def collect_dataset(task_name: str, episodes: int | None = None, seed: int = 0,
                    out_dir: str | Path | None = None, progress: bool = True) -> Path:
    """Collect and save a dataset; defaults: the pilot preset's size, `data/<task>`."""
    n = default_episodes(task_name) if episodes is None else episodes
    out = Path(out_dir) if out_dir is not None else Path("data") / task_name
    return save_dataset(collect_arrays(task_name, n, seed, progress), out)
