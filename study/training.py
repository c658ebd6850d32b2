"""Training the models of one task: the shared body of `leapt-study train` and of a session
that trains its missing models first."""

from __future__ import annotations

import time
from pathlib import Path

from study.errors import UserError


def _bar(total: int, desc: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, dynamic_ncols=True, leave=True)


def train_task_models(task: str, methods: list[str], preset_name: str, data: Path, out: Path, *,
                      seed: int | None = None, epochs: int | None = None, resume: bool = True,
                      collect_if_missing: bool = True) -> None:
    """Train `methods` (world models and/or "perspective") of `task` on the dataset at `data`,
    checkpoints to `out/<method>.pt`. A missing dataset is collected first when allowed.

    `seed=None` uses the preset's initialisation seed per method and split seed 0.
    """
    from leapt.data import split_episodes
    from leapt.dataset_io import DatasetError, load_dataset
    from leapt.presets import model_config, train_preset, train_seed
    from leapt.train import CheckpointError, train

    preset = train_preset(task, preset_name)
    if not data.exists():
        if not collect_if_missing:
            raise UserError(f"{data}: no such dataset folder; collect one with `leapt-study collect --task {task} --out {data}`")
        from study.collect import collect_dataset

        print(f"no dataset at {data}: collecting {preset.episodes} episodes of {task} first")
        collect_dataset(task, preset.episodes, seed or 0, data)
    try:
        ds = load_dataset(data)
    except DatasetError as err:
        raise UserError(str(err)) from None
    if ds.manifest.get("task") != task:
        raise UserError(f"{data}: dataset is for task {ds.manifest.get('task')!r}, not {task!r}; pass --data for the right one")
    tr, va = split_episodes(ds.episodes, preset.val_fraction, 0 if seed is None else seed)
    cfg = model_config(task)
    print(f"{task}: {len(tr)} training / {len(va)} held-out episodes of T={ds.T}, preset {preset_name}")
    for m in methods:
        n_epochs = epochs if epochs is not None else (preset.pt_epochs if m == "perspective" else preset.epochs)
        t0 = time.perf_counter()
        try:
            res = train(m, ds, tr, va, cfg, preset, out / f"{m}.pt", seed=train_seed(task, m) if seed is None else seed,
                        resume=resume, epochs=n_epochs, progress=_bar)
        except (DatasetError, CheckpointError) as err:
            raise UserError(str(err)) from None
        val = res["history"][-1]["val"] if res.get("history") else {}
        shown = ", ".join(f"{k} {v:.3g}" for k, v in val.items())
        done = "already trained" if res.get("skipped") else f"trained in {time.perf_counter() - t0:.0f} s"
        print(f"{m}: {res['step']} steps, {done} -> {out / (m + '.pt')} (held-out: {shown})")
