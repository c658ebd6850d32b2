"""The simulated-human evaluation's entry point (SPEC §5, paper §IV): its settings, the model and
classifier factories, the run over every task's test episodes and the writing of results.csv,
summary.md, meta.json and the figures. The measures are described in `study.evaluation.episode`.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from leapt.live import LiveBelief
from leapt.methods import Names
from study import names, results
from study.evaluation import metrics
from study.evaluation.episode import INSTRUMENT, LIMIT, ClassifierLike, MethodLike, evaluate_episode
from study.evaluation.figures import write_figures
from study.evaluation.plans import block_size, episode_plan, whole_blocks
from study.evaluation.targets import targets_markdown
from study.tasks import Task, make_task, task_class, task_names
from study.tasks.types import EvaluationFigures
from study.trained.store import check_folder, load_classifier, load_module, load_task_models

if TYPE_CHECKING:
    import pandas as pd

METHODS = names.METHODS
TASKS = Names(task_names)  # every registered task, read at each use (the default of an evaluation)
FIELDS = results.EVALUATION_FIELDS
#: the test plans' version in meta.json: whole blocks of hidden states, each in a seeded order
PLAN_VERSION = "balanced-blocks"

MethodFactory = Callable[[str, Task], dict[str, MethodLike]]  # (task name, task) -> {method: object}
ClassifierFactory = Callable[[str], dict[str, ClassifierLike]]  # task name -> {"world": c, "ego": c}


@dataclass
class EvalConfig:
    """Settings of one evaluation run."""

    #: default: every task registered when the run is configured (the project's three)
    tasks: tuple[str, ...] = field(default_factory=task_names)
    methods: tuple[str, ...] = METHODS
    episodes: int = 24
    particles: int = 100
    seed: int = 0
    out: Path = Path("results/evaluate")
    figures: Path | None = None  # where results_*.png go (default: out)
    checkpoints: Path = Path("models/pilot")  # models folder: shipped format or a raw checkpoints/ folder
    #: where the methods' world models come from when not `checkpoints` (e.g. one training seed's
    #: raw folder); d_chi and the classifiers always come from `checkpoints`
    world_models: Path | None = None
    progress: bool = True
    #: belief-PT human streams: "dialogue" (the task's rule, with the dialogue; default), "silent"
    #: (the task's rule, no dialogue) or "shared" (every robot input, the task's rule ignored)
    human_inputs: str = "task"


# ---- loading --------------------------------------------------------------------------------
def live_methods(cfg: EvalConfig) -> MethodFactory:
    """Factory of `LiveBelief` objects for the trained checkpoints (N particles each)."""

    def make(task_name: str, task: Task) -> dict[str, MethodLike]:

        times = checkpoint_times(EvalConfig(tasks=(task_name,), checkpoints=cfg.checkpoints))[task_name]
        specs = task.modality_specs()
        if cfg.world_models is None:
            models = load_task_models(task_name, list(cfg.methods), specs, cfg.checkpoints)
        else:
            models = load_task_models(task_name, [], specs, cfg.checkpoints)  # d_chi only
            check_folder(cfg.world_models)
            for m in cfg.methods:
                models.models[m], models.checksums[m] = load_module(task_name, m, specs, cfg.world_models)
            times.update({f"world_models/{k}": v for k, v in checkpoint_times(
                EvalConfig(tasks=(task_name,), checkpoints=cfg.world_models))[task_name].items()
                if k.split(".")[0] in cfg.methods})
        make.loaded[task_name] = {"sha256": models.checksums, "mtime_at_load": times}  # type: ignore[attr-defined]
        return {m: LiveBelief(models.models[m], models.perspective, n=cfg.particles, **task.stream_rules())
                for m in cfg.methods}

    make.loaded = {}  # type: ignore[attr-defined]
    return make


def stored_classifiers(cfg: EvalConfig) -> ClassifierFactory:
    """The task's world and ego classifiers (loaded only; a missing one is an error naming the fix)."""

    def make(task_name: str) -> dict[str, ClassifierLike]:

        return {v: load_classifier(task_name, v, cfg.checkpoints) for v in ("world", "ego")}

    return make


def checkpoint_times(cfg: EvalConfig) -> dict[str, dict[str, str]]:
    """Modification times of the checkpoints used (to say which retraining a run saw)."""
    out = {}
    for t in cfg.tasks:
        d = cfg.checkpoints / t
        out[t] = {p.name: time.strftime("%Y-%m-%dT%H:%M:%S", time.localtime(p.stat().st_mtime))
                  for p in sorted([*d.glob("*.pt"), *d.glob("*.safetensors")])} if d.exists() else {}
    return out


# ---- the run --------------------------------------------------------------------------------
def _progress(it: Iterator | range, total: int, desc: str, on: bool):
    if not on:
        return it
    from tqdm import tqdm

    return tqdm(it, total=total, desc=desc, unit="episode")


def figure_task(tasks: tuple[str, ...]) -> str | None:
    """The task of the PCA figure and the sample sheet: the first of `tasks` that declares them
    (`Task.evaluation_figures`); None where none does."""
    return next((t for t in tasks if task_class(t).evaluation_figures is not None), None)


@dataclass
class Collected:
    """What the run gathers over the tasks besides the rows: the figure task's latents (method ->
    (episode, t, [N, D])) and sample sheet, and each method's seconds per episode."""

    rows: list[dict] = field(default_factory=list)
    latents: dict[str, list[tuple[int, int, np.ndarray]]] = field(default_factory=dict)
    sheet: dict[str, list[dict]] = field(default_factory=dict)
    seconds: dict[str, dict[str, list[float]]] = field(default_factory=dict)


def evaluate_task(cfg: EvalConfig, task_name: str, n_episodes: int, method_factory: MethodFactory,
                  classifier_factory: ClassifierFactory, figures: EvaluationFigures | None,
                  into: Collected) -> None:
    """One task's test episodes, added to `into`; `figures`: this is the figure task (its latents
    are kept, and the first episode of the sheet's hidden state goes on the sample sheet)."""
    task, scratch = make_task(task_name), make_task(task_name)
    try:
        methods = method_factory(task_name, task)
        clfs = classifier_factory(task_name)
        sheet_done = False
        for e in _progress(range(n_episodes), n_episodes, task_name, cfg.progress):
            plan = episode_plan(task_name, e, cfg.seed)
            on_sheet = figures is not None and not sheet_done and plan.hidden == figures.sheet_hidden
            sheet_done |= on_sheet
            res = evaluate_episode(task, scratch, plan, e, methods, clfs, cfg.particles, cfg.seed,
                                   keep_latents=figures is not None, keep_sheet=on_sheet,
                                   human_inputs=cfg.human_inputs)
            into.rows += res.rows
            for m, zs in res.latents.items():
                into.latents.setdefault(m, []).extend((e, t, z) for t, z in zs)
            into.sheet.update(res.sheet)
            for m, sec in res.seconds.items():
                into.seconds.setdefault(task_name, {}).setdefault(m, []).append(sec)
    finally:
        task.close()
        scratch.close()


def evaluate(cfg: EvalConfig, method_factory: MethodFactory | None = None,
             classifier_factory: ClassifierFactory | None = None) -> dict:
    """Run every task's test episodes, write results.csv, summary.md, meta.json and the figures."""
    import torch

    torch.set_num_threads(1)
    method_factory = method_factory or live_methods(cfg)
    classifier_factory = classifier_factory or stored_classifiers(cfg)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    episodes_per_task = rounded_episodes(cfg)
    shown = figure_task(cfg.tasks)
    figures = task_class(shown).evaluation_figures if shown else None
    got = Collected()
    for task_name in cfg.tasks:
        evaluate_task(cfg, task_name, episodes_per_task[task_name], method_factory, classifier_factory,
                      figures if task_name == shown else None, got)
    rows = got.rows
    write_csv(rows, out / "results.csv")
    fig_dir = Path(cfg.figures) if cfg.figures else out
    fig_dir.mkdir(parents=True, exist_ok=True)
    written = write_figures(rows, got.latents, got.sheet, fig_dir, cfg.methods, figures)
    summary = summary_markdown(rows, cfg)
    (out / "summary.md").write_text(summary, encoding="utf-8")
    meta = {"tasks": list(cfg.tasks), "methods": list(cfg.methods), "episodes": cfg.episodes,
            "episodes_per_task": episodes_per_task, "plan": PLAN_VERSION,
            "human_inputs": cfg.human_inputs,
            "particles": cfg.particles, "seed": cfg.seed, "eps": metrics.EPS,
            "checkpoints": str(cfg.checkpoints),
            "world_models": str(cfg.world_models) if cfg.world_models is not None else None,
            "checkpoints_loaded": getattr(method_factory, "loaded", {}),
            "seconds_per_episode": {t: {m: float(np.mean(v)) for m, v in d.items()} for t, d in got.seconds.items()},
            "figures": [str(p) for p in written]}
    (out / "meta.json").write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    return {"rows": rows, "csv": out / "results.csv", "figures": written, "summary": summary, "meta": meta}


def rounded_episodes(cfg: EvalConfig) -> dict[str, int]:
    """Episodes per task: `cfg.episodes` rounded up to whole blocks of the task's hidden states,
    saying so where it rounds (a partial block would weigh some hidden states more)."""
    out = {t: whole_blocks(t, cfg.episodes) for t in cfg.tasks}
    for t, n in out.items():
        if n != cfg.episodes:
            blocks = n // block_size(t)
            print(f"{t}: {cfg.episodes} episodes rounded up to {n}, {blocks} whole block{'s' * (blocks > 1)} "
                  f"of its {block_size(t)} hidden states", flush=True)
    return out


def write_csv(rows: list[dict], path: Path) -> Path:
    """The tidy table: one row per task, condition, method, episode, step and measure (written
    atomically, study.results)."""
    return results.write_table(path, ({**r, "value": results.format_value(r["value"])} for r in rows), FIELDS)


def summary_markdown(rows: list[dict], cfg: EvalConfig) -> str:
    """Mean KL per task × measure × method (over episodes and steps) and per step."""
    import pandas as pd

    df = pd.DataFrame(rows)
    order = [*cfg.methods, LIMIT]
    per_task = ", ".join(f"{t} {df[df.task == t].episode.nunique()}" for t in cfg.tasks)
    lines = [f"episodes per task (whole blocks of hidden states): {per_task}; N = {cfg.particles} samples, "
             f"ε = {metrics.EPS}, seed {cfg.seed}", ""]
    kl = df[df.measure.str.endswith("_kl")]
    mean = kl.groupby(["task", "measure", "method"])["value"].mean().unstack()
    mean = mean[[m for m in order if m in mean.columns]]
    lines += ["## Mean KL over steps and episodes", "", _md(mean.reset_index()), ""]
    lines += ["## Per hidden state (mean over its episodes and their steps)", ""]
    for (task, measure), g in kl.groupby(["task", "measure"], sort=False):
        tab = g.groupby(["condition", "hidden", "method"])["value"].mean().unstack()
        tab = tab[[m for m in order if m in tab.columns]]
        n = g.groupby(["condition", "hidden"]).episode.nunique().rename("episodes")
        lines += [f"### {task} / {measure}", "", _md(tab.join(n).reset_index()), ""]
    lines += ["## Per step (mean over episodes)", ""]
    for (task, measure), g in kl.groupby(["task", "measure"], sort=False):
        tab = g.groupby(["step", "method"])["value"].mean().unstack()
        tab = tab[[m for m in order if m in tab.columns]]
        lines += [f"### {task} / {measure}", "", _md(tab.reset_index()), ""]
    diag = df[df.measure.str.endswith(("_distinct", "_consistent"))]
    if len(diag):
        d = diag.groupby(["task", "measure", "method"])["value"].mean().unstack()
        lines += ["## Diagnostics (mean over steps and episodes)", "",
                  _md(d[[m for m in cfg.methods if m in d.columns]].reset_index()), ""]
        per = diag.groupby(["task", "measure", "step", "method"])["value"].mean().unstack()
        lines += ["## Diagnostics per step", "",
                  _md(per[[m for m in cfg.methods if m in per.columns]].reset_index()), ""]
    ins = df[df.method == INSTRUMENT]
    if len(ins):
        acc = ins.groupby(["task", "measure"])["value"].agg(["mean", "count"]).reset_index()
        lines += ["## Instrument: classifier accuracy on the true renders of the test steps", "", _md(acc), ""]
    fb = df[df.measure.isin(["fb_accuracy", "fb_cond_accuracy"])]
    if len(fb):
        last = fb[fb.step == fb.step.max()]
        acc = last.groupby(["measure", "condition", "method"])["value"].mean().unstack()
        lines += [f"## False-Belief accuracy at the last step (t = {int(fb.step.max())})", "",
                  _md(acc[[m for m in cfg.methods if m in acc.columns]].reset_index()), ""]

    lines += ["## Targets (this run; 95 % bootstrap CI over episodes, resampled within hidden states)", "",
              targets_markdown([df]), ""]
    return "\n".join(lines)


def _md(df: pd.DataFrame) -> str:
    cols = list(df.columns)
    out = ["| " + " | ".join(str(c) for c in cols) + " |", "|" + " --- |" * len(cols)]
    for r in df.itertuples(index=False):
        out.append("| " + " | ".join(f"{v:.3f}" if isinstance(v, float) else str(v) for v in r) + " |")
    return "\n".join(out)

