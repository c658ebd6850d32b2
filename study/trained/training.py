"""Training the models of one task: the shared body of `leapt-study train` and of a session
that trains its missing models first."""

from __future__ import annotations

import time
from pathlib import Path

from leapt.data import split_episodes
from leapt.dataset_io import Dataset, DatasetError, load_dataset
from leapt.methods import PERSPECTIVE, method
from leapt.train import CheckpointError, load_checkpoint, train
from study.collect import collect_dataset
from study.errors import UserError
from study.instrument.classifiers import Classifier, checkpoint_path
from study.tasks import model_config, train_preset, train_seed
from study.trained import shipped
from study.trained.checks import (
    ModelCheck,
    check_perspective,
    check_world_model,
    format_table,
    write_checks,
)


def _bar(total: int, desc: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, dynamic_ncols=True, leave=True)


def train_task_models(task: str, methods: list[str], preset_name: str, data: Path, out: Path, *,
                      seed: int | None = None, epochs: int | None = None, resume: bool = True,
                      collect_if_missing: bool = True, classifiers: Path | None = None) -> Dataset:
    """Train `methods` (world models and/or "perspective") of `task` on the dataset at `data`,
    checkpoints to `out/<method>.pt`. A missing dataset is collected first when allowed.

    `seed=None` uses the preset's initialisation seed per method and split seed 0. Returns the
    loaded dataset (the check table reads the same one).
    """

    preset = train_preset(task, preset_name)
    if not data.exists():
        if not collect_if_missing:
            raise UserError(f"{data}: no such dataset folder; collect one with `leapt-study collect --task {task} --out {data}`")

        print(f"no dataset at {data}: collecting {preset.episodes} episodes of {task} first")
        collect_dataset(task, preset.episodes, seed or 0, data)
    try:
        ds = load_dataset(data)
    except DatasetError as err:
        raise UserError(str(err)) from None
    if ds.manifest.get("task") != task:
        raise UserError(f"{data}: dataset is for task {ds.manifest.get('task')!r}, not {task!r}; pass --data for the right one")
    tr, va = split_episodes(ds.episodes, preset.val_fraction, 0 if seed is None else seed)
    clf_root = classifier_root(out, classifiers)
    world_clf = _world_classifier(task, clf_root) if any(map(has_codebook, methods)) else None
    cfg = model_config(task)
    print(f"{task}: {len(tr)} training / {len(va)} held-out episodes of T={ds.T}, preset {preset_name}")
    for m in methods:
        n_epochs = epochs if epochs is not None else (preset.pt_epochs if m == PERSPECTIVE else preset.epochs)
        init = train_seed(task, m) if seed is None else seed
        for attempt in range(1 + (MAX_RESEEDS if has_codebook(m) else 0)):
            t0 = time.perf_counter()
            try:
                res = train(m, ds, tr, va, cfg, preset, out / f"{m}.pt", seed=init, resume=resume and attempt == 0,
                            epochs=n_epochs, progress=_bar)
            except (DatasetError, CheckpointError) as err:
                raise UserError(str(err)) from None
            val = res["history"][-1]["val"] if res.get("history") else {}
            shown = ", ".join(f"{k} {v:.3g}" for k, v in val.items())
            done = "already trained" if res.get("skipped") else f"trained in {time.perf_counter() - t0:.0f} s"
            print(f"{m}: {res['step']} steps, {done} -> {out / (m + '.pt')} (held-out: {shown})")
            lost = _classes_without_code(task, m, ds, out, world_clf) if has_codebook(m) else []
            _record_attempt(out, m, init, lost)
            if not lost or attempt == MAX_RESEEDS:
                break
            # The rule, fixed before any result: a codebook (LEAPT's) that leaves a class without a code
            # of its own (q(h | y) collapsed) is retrained from the next seed, at most MAX_RESEEDS times.
            init += RESEED_STEP
            print(f"{m}: classes without a code ({', '.join(lost)}): retraining from seed {init} (re-seed rule)")
    return ds


MAX_RESEEDS = 2  #: retrains of a model whose codebook leaves a class without a code
RESEED_STEP = 1000  #: the next initialisation seed is seed + RESEED_STEP (the split stays)


def has_codebook(name: str) -> bool:
    """Whether model `name` (a method or d_chi) has a codebook q(h | y) (its registry entry says:
    `leapt.methods.Method.codebook`): the re-seed rule and the world classifier apply to it."""
    return name != PERSPECTIVE and method(name).codebook


def classifier_root(out: Path, classifiers: Path | None = None) -> Path:
    """Where the check table and the re-seed rule find the task's classifiers: `classifiers`, or
    `<out>/../classifiers` (checkpoints/classifiers beside checkpoints/<task>)."""
    return Path(classifiers) if classifiers is not None else Path(out).parent / "classifiers"


def _load_classifier(task: str, view: str, root: Path) -> Classifier:
    """The task's `view` classifier from `root`: a classifiers checkpoint folder, or a shipped
    models folder (e.g. models/pilot, whose classifiers are the evaluation's instrument)."""
    if shipped.is_shipped(root):
        return shipped.load_classifier(root, task, view)
    return Classifier.load(checkpoint_path(task, view, root))


def _world_classifier(task: str, root: Path):
    """The world classifier the re-seed rule reads, or None with a warning up front: without it a
    collapsed LEAPT codebook would go unnoticed until the check table (and is not re-seeded)."""
    import sys

    try:
        return _load_classifier(task, "world", root)
    except Exception as err:  # noqa: BLE001 - any unreadable classifier: no rule, said before training
        print(f"WARNING: the re-seed rule is off for {task}'s LEAPT models: no usable world classifier in {root} "
              f"({err}); pass --classifiers DIR (e.g. checkpoints/classifiers) or train them with "
              f"`leapt-study classifiers train --task {task}`", file=sys.stderr)
        return None


def _classes_without_code(task: str, method: str, ds: Dataset, out: Path, clf: Classifier | None) -> list[str]:
    """Classes of `task` that own no q(h | y) code in the checkpoint at `out` (empty without a
    classifier `clf`: then nothing is re-seeded, as said before training)."""

    if clf is None:
        return []
    module, ck = load_checkpoint(out / f"{method}.pt", task, method, specs=ds.specs)
    return check_world_model(method, module, ds, ck["val_episodes"], clf, {}).classes_without_code


def _record_attempt(out: Path, method: str, seed: int, lost: list[str]) -> None:
    """Append one training attempt to `out/attempts.json` (every attempt is reported)."""
    import json

    path = out / "attempts.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    data = json.loads(path.read_text()) if path.exists() else []
    data.append({"method": method, "seed": seed, "classes_without_code": lost})
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=2))
    tmp.replace(path)


def run_checks(task: str, methods: list[str], data: Path, out: Path, classifiers: Path | None = None,
               ds: Dataset | None = None) -> list[ModelCheck]:
    """The check table of `task`'s trained models (study.trained.checks), printed, written to
    `out/checks.json`, with a warning per failed check. Needs the task's classifiers."""
    import sys


    root = classifier_root(out, classifiers)
    try:
        clf = {v: _load_classifier(task, v, root) for v in ("world", "ego")}
    except Exception as err:  # noqa: BLE001 - any unreadable classifier means: no checks, said plainly
        print(f"WARNING: no check table for {task}: the evaluation classifiers in {root} are unusable ({err}); "
              f"train them with `leapt-study classifiers train --task {task}`", file=sys.stderr)
        return []
    ds = ds if ds is not None else load_dataset(data)
    checks = []
    for m in methods:
        try:
            module, ck = load_checkpoint(out / f"{m}.pt", task, m, specs=ds.specs)
        except CheckpointError as err:
            print(f"WARNING: {err}", file=sys.stderr)
            continue
        val = ck["history"][-1]["val"] if ck.get("history") else {}
        episodes = ck["val_episodes"]
        if m == PERSPECTIVE:
            checks.append(check_perspective(module, ds, episodes, clf["ego"], val))
        else:
            checks.append(check_world_model(m, module, ds, episodes, clf["world"], val))
    print(f"\n{task}: checks on {len(episodes)} held-out episodes\n" + format_table(checks))
    for c in checks:
        for f in c.failures:
            print(f"WARNING: {task}/{c.method}: {f}", file=sys.stderr)
    write_checks(checks, out / "checks.json")
    return checks
