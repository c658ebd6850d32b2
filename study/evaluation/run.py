"""Simulated-human evaluation (SPEC §5, paper §IV): robot belief, visual and belief perspective taking.

Per task the test episodes run under the paper's test conditions (:func:`episode_plan`); every
method sees the same steps (the robot's policy never depends on a method). At every step and for
every method the N decoded samples are labelled by the task's classifiers c(.) and compared with
the Bayes-rational ground truth:

- ``robot_belief``: c_world(sample_world) against ``truth.robot_belief``.
- ``visual_pt``: c_ego(predict_human_view at the human pose) against the distribution of what the
  human's view *shows*, given the robot's information (paper: "uniform over all objects before
  any communication, equal across brown objects after 'brown'"), i.e.
  Σ_h p_R(h) onehot(label_h). Only scored where the human's true view shows the hidden thing
  (``truth.visible['human']``); elsewhere the ego classifier has no valid label.
- ``belief_pt``: c_world(predict_human_belief) against the human's belief as the robot should
  predict it from its own information, p_B = Σ_h p_R(h) human_belief_h (the marginal of the
  paper's conditional measure over the sampled human views; the human study's target, too).
- ``belief_pt_true``: the same samples against ``truth.human_belief`` of the real episode (the
  literal target; a robot that does not know the hidden state cannot reach 0 here).
- ``belief_pt_cond``: the paper's conditional KL, E_{x^H}[KL(p̂(c(ŷ^H) | x^H) ‖ p(c(y^H) | x^H))],
  with the human streams grouped by the class of the robot particle that generated their views:
  group r is scored against p_{B|r} = Σ_{h: label_h = r} p_R(h) human_belief_h / Σ p_R(h).

h ranges over the task's hidden hypotheses (tools, hole positions, drill box); for each, a scratch
copy of the task replays the episode's actions, queries and answers (:func:`hypothesis_truths`),
which gives its label and its simulated human's belief. p_R(h) is the robot's exact belief.

Beside every KL are ``*_distinct`` (classes the N samples cover) and ``*_consistent`` (share on
classes the target allows). False-Belief adds ``fb_accuracy`` (argmax of the belief-PT histogram
vs argmax of ``truth.human_belief``) and ``fb_cond_accuracy`` (per human stream: its belief side
vs the side the conditional truth p_{B|r} gives for its robot particle). The pseudo-method
``bayes_limit`` holds the expected KL of an exact sampler, (K_support − 1) / (2N) (for
``belief_pt_true``: KL(s_ε(p_B) ‖ s_ε(truth.human_belief)), the best a robot with its information
can do); ``instrument`` holds the classifiers' accuracy on the step's true renders.
"""

from __future__ import annotations

import csv
import json
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from study import names
from study.evaluation import metrics
from study.tasks import TASK_NAMES, task_class, task_names
from study.tasks.base import TestPlan

METHODS = names.METHODS
TASKS = TASK_NAMES  # the project's tasks (the default of an evaluation)
FIELDS = ("task", "condition", "method", "episode", "step", "measure", "value")
KL_MEASURES = ("robot_belief", "visual_pt", "belief_pt")
EXTRA_KL = ("belief_pt_true", "belief_pt_cond")
LIMIT = "bayes_limit"
INSTRUMENT = "instrument"  # the classifiers on the true renders
EGO_IMAGE = "robot_image"  # the ego image name d_chi predicts


# ---- interfaces (LiveBelief and Classifier satisfy them; tests pass fakes) ------------------
class MethodLike(Protocol):
    """What the evaluation needs of a method: the `leapt.live.LiveBelief` interface."""

    human: dict

    def reset(self, seed: int | None = None) -> None: ...

    def observe(self, step: dict, human: dict | None = None) -> Any: ...

    def sample_world(self, n: int | None = None) -> dict: ...

    def predict_human_view(self, pose: Any, n: int | None = None) -> dict: ...

    def predict_human_belief(self, n: int | None = None) -> dict: ...


class ClassifierLike(Protocol):
    """A c(.): images [n, 64, 64, 3] uint8 -> class indices [n]."""

    def predict(self, images: np.ndarray) -> np.ndarray: ...


MethodFactory = Callable[[str, Any], dict[str, MethodLike]]  # (task name, task) -> {method: object}
ClassifierFactory = Callable[[str], dict[str, ClassifierLike]]  # task name -> {"world": c, "ego": c}


@dataclass
class EvalConfig:
    """Settings of one evaluation run."""

    tasks: tuple[str, ...] = TASKS
    methods: tuple[str, ...] = METHODS
    episodes: int = 24
    particles: int = 100
    seed: int = 0
    out: Path = Path("results/evaluate")
    figures: Path | None = None  # where results_*.png go (default: out)
    checkpoints: Path = Path("models/pilot")  # models folder: shipped format or a raw checkpoints/ folder
    figure_task: str = "fetch_tool"  # the task of the paper's PCA figure and qualitative sample sheet
    sheet_episode: int = 2  # its episode on the sheet (Fetch-Tool's instruction 2: brown table)
    progress: bool = True
    #: belief-PT human streams: "dialogue" (the task's rule, with the dialogue; default), "silent"
    #: (the task's rule, no dialogue) or "shared" (every robot input, the task's rule ignored)
    human_inputs: str = "task"


# ---- test conditions ------------------------------------------------------------------------
def episode_plan(task_name: str, episode: int, seed: int) -> TestPlan:
    """The paper's test condition for `episode` (balanced over the hidden states by the task)."""
    if task_name not in task_names():
        raise ValueError(f"unknown task {task_name!r}; expected one of {list(task_names())}")
    reset_seed = int(np.random.SeedSequence([seed, 1000 + task_names().index(task_name), episode]).generate_state(1)[0])
    return task_class(task_name).test_plan(episode, reset_seed)


@dataclass
class Record:
    """A step of the real episode and what the robot did next."""

    step: Any
    arrays: dict
    action: str | None = None
    query: str | None = None
    answer: str | None = None


def run_world(task: Any, plan: TestPlan) -> list[Record]:
    """Play the test episode with honest answers (the methods only watch); returns its steps."""
    step = task.reset(plan.reset_seed, **plan.options)
    records = [Record(step, task.step_arrays(step))]
    act = task.test_actor(plan)
    while not step.done:
        action, query = act(step)
        answer = task.honest_answer(query)
        records[-1].action, records[-1].query, records[-1].answer = action, query, answer
        step = task.step(action, query, answer)
        records.append(Record(step, task.step_arrays(step)))
    return records


@dataclass
class Hyp:
    """Per step: every hypothesis' label, human belief, human visibility and robot weight."""

    labels: np.ndarray  # [H]
    human: np.ndarray  # [H, K]
    visible: np.ndarray  # [H] bool
    weights: np.ndarray  # [H], p_R(h)


def hypothesis_truths(scratch: Any, plan: TestPlan, records: list[Record]) -> list[Hyp]:
    """Replay the episode under every hidden hypothesis; the robot's weight of each per step."""
    per_h = []
    for h in plan.hypotheses:
        opts = dict(plan.options, **{plan.hypothesis_key: h})
        step = scratch.reset(plan.reset_seed, **opts)
        steps = [step]
        for rec in records[:-1]:
            step = scratch.step(rec.action, rec.query, rec.answer)
            steps.append(step)
        per_h.append(steps)
    out = []
    for t, rec in enumerate(records):
        tr = rec.step.truth
        labels = np.array([s[t].truth.label for s in per_h])
        human = np.stack([s[t].truth.human_belief for s in per_h])
        visible = np.array([s[t].truth.visible["human"] for s in per_h])
        out.append(Hyp(labels, human, visible, robot_weights(scratch.name, tr, labels)))
    return out


def robot_weights(task_name: str, truth: Any, labels: np.ndarray) -> np.ndarray:
    """p_R(h): the robot's exact belief over the hypotheses (tools / hole positions / drill box):
    the task's finer-grained belief where it has one (`Truth.fine["robot"]`, one weight per
    hypothesis), else the label belief shared among the hypotheses of each label."""
    if "robot" in truth.fine:
        w = np.asarray(truth.fine["robot"], dtype=float)
    else:  # one hypothesis per label class at every step
        w = np.asarray(truth.robot_belief, dtype=float)[labels]
        counts = np.bincount(labels, minlength=len(truth.robot_belief))[labels]
        w = w / counts
    return w / w.sum()


def targets(hyp: Hyp, k: int) -> dict[str, np.ndarray]:
    """The marginal targets: what the human's view shows (visual PT) and believes (belief PT)."""
    onehot = np.eye(k)[hyp.labels]
    seen = hyp.weights * hyp.visible
    visual = (seen[:, None] * onehot).sum(0)
    visual = visual / visual.sum() if visual.sum() > 0 else np.full(k, 1.0 / k)
    belief = (hyp.weights[:, None] * hyp.human).sum(0)
    return {"visual_pt": visual, "belief_pt": belief / belief.sum()}


def conditional_targets(hyp: Hyp, k: int) -> dict[int, np.ndarray]:
    """p_{B|r} for every robot class r the robot's belief allows."""
    out = {}
    for r in range(k):
        m = (hyp.labels == r) * hyp.weights
        if m.sum() > 0:
            p = (m[:, None] * hyp.human).sum(0)
            out[r] = p / p.sum()
    return out


def conditional_kl(robot_labels: np.ndarray, human_labels: np.ndarray, cond: dict[int, np.ndarray],
                   fallback: np.ndarray) -> float:
    """Σ_r (n_r / N) KL(hist(human labels of group r) ‖ p_{B|r}); a robot class the truth rules out
    is scored against the marginal `fallback`."""
    total, n = 0.0, len(robot_labels)
    for r in np.unique(robot_labels):
        sel = robot_labels == r
        p = cond.get(int(r), fallback)
        total += sel.sum() / n * metrics.kl_of_labels(human_labels[sel], p)
    return float(total)


def conditional_accuracy(robot_labels: np.ndarray, human_labels: np.ndarray, cond: dict[int, np.ndarray],
                         fallback: np.ndarray) -> float:
    """Share of human streams whose belief class is the most likely one under p_{B|r}."""
    scores = []
    for r, b in zip(robot_labels, human_labels, strict=True):
        p = cond.get(int(r), fallback)
        scores.append(metrics.belief_accuracy(np.eye(len(p))[int(b)], p))
    return float(np.mean(scores))


# ---- one episode ----------------------------------------------------------------------------
@dataclass
class EpisodeOutput:
    """Rows of one episode plus what the figures need."""

    rows: list[dict]
    latents: dict[str, list[tuple[int, np.ndarray]]] = field(default_factory=dict)  # method -> (t, [N, D])
    sheet: dict[str, list[dict]] = field(default_factory=dict)  # method -> per step images
    seconds: dict[str, float] = field(default_factory=dict)


def _images(d: dict, name: str | None = None) -> np.ndarray:
    return np.asarray(d[name] if name else next(iter(d.values())))


def _latents(lb: MethodLike) -> np.ndarray | None:
    parts = (lb.human or {}).get("particles") if isinstance(getattr(lb, "human", None), dict) else None
    if not parts:
        return None
    n = next(iter(parts.values())).shape[0]
    return np.concatenate([np.asarray(v, dtype=np.float32).reshape(n, -1) for _, v in sorted(parts.items())], 1)


def evaluate_episode(task: Any, scratch: Any, plan: TestPlan, episode: int, methods: dict[str, MethodLike],
                     classifiers: dict[str, ClassifierLike], n: int, seed: int, keep_latents: bool = False,
                     keep_sheet: bool = False, human_inputs: str = "task") -> EpisodeOutput:
    """All measures of one test episode for every method (each method reset with its own seed)."""
    records = run_world(task, plan)
    hyps = hypothesis_truths(scratch, plan, records)
    k = len(task.label_classes)
    out = EpisodeOutput(rows=[])
    name = task.name

    def row(method: str, t: int, measure: str, value: float) -> None:
        out.rows.append({"task": name, "condition": plan.condition, "method": method, "episode": episode,
                         "step": t, "measure": measure, "value": float(value)})

    for t, (rec, hyp) in enumerate(zip(records, hyps, strict=True)):
        tr = rec.step.truth
        tg = targets(hyp, k)
        tg["robot_belief"] = np.asarray(tr.robot_belief, dtype=float)
        visible = bool(tr.visible["human"])
        for measure in KL_MEASURES:
            if measure == "visual_pt" and not visible:
                continue
            row(LIMIT, t, f"{measure}_kl", metrics.expected_sampling_kl(int((tg[measure] > 0).sum()), n))
        row(LIMIT, t, "belief_pt_true_kl", metrics.kl(metrics.smooth(tg["belief_pt"]), tr.human_belief))
        row(LIMIT, t, "belief_pt_cond_kl", 0.0)
        # the instrument on the true renders of this step (must be right, else the KLs measure c)
        row(INSTRUMENT, t, "world_accuracy", float(classifiers["world"].predict(rec.step.images["world"][None])[0] == tr.label))
        if visible:
            row(INSTRUMENT, t, "ego_accuracy", float(classifiers["ego"].predict(rec.step.images["human"][None])[0] == tr.label))
    for i, (m, lb) in enumerate(methods.items()):
        t0 = time.perf_counter()
        lb.reset(seed=int(np.random.SeedSequence([seed, task_names().index(name), episode, i]).generate_state(1)[0]))
        for t, (rec, hyp) in enumerate(zip(records, hyps, strict=True)):
            tr = rec.step.truth
            hears = None if human_inputs == "task" else human_inputs == "dialogue"
            lb.observe(rec.arrays, human=None if human_inputs == "shared"
                       else task.human_stream_inputs(rec.step, dialogue=hears))
            robot = classifiers["world"].predict(_images(lb.sample_world(n)))
            views_img = _images(lb.predict_human_view(rec.arrays["human_pose"], n), EGO_IMAGE)
            belief_img = _images(lb.predict_human_belief(n))
            human = classifiers["world"].predict(belief_img)
            tg = targets(hyp, k)
            labels = {"robot_belief": (robot, np.asarray(tr.robot_belief, float)), "belief_pt": (human, tg["belief_pt"])}
            if tr.visible["human"]:
                labels["visual_pt"] = (classifiers["ego"].predict(views_img), tg["visual_pt"])
            for measure, (lab, p) in labels.items():
                row(m, t, f"{measure}_kl", metrics.kl_of_labels(lab, p))
                row(m, t, f"{measure}_distinct", metrics.distinct_classes(lab))
                row(m, t, f"{measure}_consistent", metrics.consistent_share(lab, p))
            row(m, t, "belief_pt_true_kl", metrics.kl_of_labels(human, tr.human_belief))
            cond = conditional_targets(hyp, k)
            row(m, t, "belief_pt_cond_kl", conditional_kl(robot, human, cond, tg["belief_pt"]))
            if task.belief_accuracy_measured:
                row(m, t, "fb_accuracy", metrics.belief_accuracy(metrics.histogram(human, k), tr.human_belief))
                row(m, t, "fb_cond_accuracy", conditional_accuracy(robot, human, cond, tg["belief_pt"]))
            if keep_latents:
                z = _latents(lb)
                if z is not None:
                    out.latents.setdefault(m, []).append((t, z))
            if keep_sheet:
                out.sheet.setdefault(m, []).append({"views": views_img[:10], "beliefs": belief_img[:10],
                                                    "truth_view": rec.step.images["human"], "t": t,
                                                    "message": rec.step.message})
        out.seconds[m] = time.perf_counter() - t0
    return out


# ---- loading --------------------------------------------------------------------------------
def live_methods(cfg: EvalConfig) -> MethodFactory:
    """Factory of `LiveBelief` objects for the trained checkpoints (N particles each)."""

    def make(task_name: str, task: Any) -> dict[str, MethodLike]:
        from leapt.live import LiveBelief
        from study.models.store import load_task_models

        times = checkpoint_times(EvalConfig(tasks=(task_name,), checkpoints=cfg.checkpoints))[task_name]
        models = load_task_models(task_name, list(cfg.methods), task.modality_specs(), cfg.checkpoints)
        make.loaded[task_name] = {"sha256": models.checksums, "mtime_at_load": times}  # type: ignore[attr-defined]
        return {m: LiveBelief(models.models[m], models.perspective, n=cfg.particles,
                              resample_streams=task.static_hidden_state) for m in cfg.methods}

    make.loaded = {}  # type: ignore[attr-defined]
    return make


def stored_classifiers(cfg: EvalConfig) -> ClassifierFactory:
    """The task's world and ego classifiers (loaded only; a missing one is an error naming the fix)."""

    def make(task_name: str) -> dict[str, ClassifierLike]:
        from study.models.store import load_classifier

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


def evaluate(cfg: EvalConfig, method_factory: MethodFactory | None = None,
             classifier_factory: ClassifierFactory | None = None) -> dict:
    """Run every task's test episodes, write results.csv, summary.md, meta.json and the figures."""
    import torch

    from study.tasks import make_task

    torch.set_num_threads(1)
    method_factory = method_factory or live_methods(cfg)
    classifier_factory = classifier_factory or stored_classifiers(cfg)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    latents: dict[str, list[tuple[int, int, np.ndarray]]] = {}
    sheet: dict = {}
    seconds: dict[str, dict[str, list[float]]] = {}
    for task_name in cfg.tasks:
        task, scratch = make_task(task_name), make_task(task_name)
        try:
            methods = method_factory(task_name, task)
            clfs = classifier_factory(task_name)
            for e in _progress(range(cfg.episodes), cfg.episodes, task_name, cfg.progress):
                plan = episode_plan(task_name, e, cfg.seed)
                res = evaluate_episode(task, scratch, plan, e, methods, clfs, cfg.particles, cfg.seed,
                                       keep_latents=task_name == cfg.figure_task,
                                       keep_sheet=task_name == cfg.figure_task and e == min(cfg.sheet_episode, cfg.episodes - 1),
                                       human_inputs=cfg.human_inputs)
                rows += res.rows
                for m, zs in res.latents.items():
                    latents.setdefault(m, []).extend((e, t, z) for t, z in zs)
                sheet.update(res.sheet)
                for m, s in res.seconds.items():
                    seconds.setdefault(task_name, {}).setdefault(m, []).append(s)
        finally:
            task.close()
            scratch.close()
    write_csv(rows, out / "results.csv")
    fig_dir = Path(cfg.figures) if cfg.figures else out
    fig_dir.mkdir(parents=True, exist_ok=True)
    written = write_figures(rows, latents, sheet, fig_dir, cfg.methods)
    summary = summary_markdown(rows, cfg)
    (out / "summary.md").write_text(summary, encoding="utf-8")
    meta = {"tasks": list(cfg.tasks), "methods": list(cfg.methods), "episodes": cfg.episodes,
            "human_inputs": cfg.human_inputs,
            "particles": cfg.particles, "seed": cfg.seed, "eps": metrics.EPS,
            "checkpoints": str(cfg.checkpoints), "checkpoints_loaded": getattr(method_factory, "loaded", {}),
            "seconds_per_episode": {t: {m: float(np.mean(v)) for m, v in d.items()} for t, d in seconds.items()},
            "figures": [str(p) for p in written]}
    (out / "meta.json").write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    return {"rows": rows, "csv": out / "results.csv", "figures": written, "summary": summary, "meta": meta}


def write_csv(rows: list[dict], path: Path) -> Path:
    """The tidy table: one row per task, condition, method, episode, step and measure."""
    with open(path, "w", encoding="utf-8", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS, lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({**r, "value": repr(round(float(r["value"]), 10))})
    return path


def summary_markdown(rows: list[dict], cfg: EvalConfig) -> str:
    """Mean KL per task × measure × method (over episodes and steps) and per step."""
    import pandas as pd

    df = pd.DataFrame(rows)
    order = [*cfg.methods, LIMIT]
    lines = [f"episodes {cfg.episodes} per task, N = {cfg.particles} samples, ε = {metrics.EPS}, seed {cfg.seed}", ""]
    kl = df[df.measure.str.endswith("_kl")]
    mean = kl.groupby(["task", "measure", "method"])["value"].mean().unstack()
    mean = mean[[m for m in order if m in mean.columns]]
    lines += ["## Mean KL over steps and episodes", "", _md(mean.reset_index()), ""]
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
    from study.evaluation.targets import targets_markdown

    lines += ["## Targets of the science issue (this run)", "", targets_markdown([df]), ""]
    return "\n".join(lines)


def _md(df: Any) -> str:
    cols = list(df.columns)
    out = ["| " + " | ".join(str(c) for c in cols) + " |", "|" + " --- |" * len(cols)]
    for r in df.itertuples(index=False):
        out.append("| " + " | ".join(f"{v:.3f}" if isinstance(v, float) else str(v) for v in r) + " |")
    return "\n".join(out)


# ---- figures --------------------------------------------------------------------------------
LABELS = {**{m: names.DISPLAY[m] for m in METHODS}, LIMIT: "exact sampler (N)"}
COLOURS = {**{m: names.hex_colour(m) for m in METHODS}, LIMIT: "0.4"}
ROW_TITLES = {"robot_belief": "robot belief", "visual_pt": "visual PT", "belief_pt": "belief PT"}


def _ci(values: np.ndarray) -> tuple[float, float]:
    """Mean and the half width of a 95% t interval over episodes."""
    from scipy import stats

    v = np.asarray(values, dtype=float)
    if v.size < 2:
        return float(v.mean()), 0.0
    return float(v.mean()), float(stats.t.ppf(0.975, v.size - 1) * v.std(ddof=1) / np.sqrt(v.size))


def write_figures(rows: list[dict], latents: dict, sheet: dict, out: Path, methods: tuple[str, ...]) -> list[Path]:
    """results_kl.png, results_false_belief.png, results_pca.png and results_samples.png (those the
    rows allow)."""
    import matplotlib

    matplotlib.use("Agg")
    import pandas as pd

    df = pd.DataFrame(rows)
    written = [kl_figure(df, out / "results_kl.png", methods)]
    if (df.measure == "fb_accuracy").any():
        written.append(fb_figure(df, out / "results_false_belief.png", methods))
    if latents:
        written.append(pca_figure(latents, out / "results_pca.png", methods))
    if sheet:
        written.append(sample_sheet(sheet, out / "results_samples.png", methods))
    return written


def kl_figure(df: Any, path: Path, methods: tuple[str, ...]) -> Path:
    """The paper's figure: rows robot belief / visual PT / belief PT, columns tasks, a line per method."""
    import matplotlib.pyplot as plt

    tasks = [t for t in task_names() if t in set(df.task)]
    fig, axes = plt.subplots(3, len(tasks), figsize=(4.2 * len(tasks), 9), squeeze=False)
    for j, task in enumerate(tasks):
        for i, measure in enumerate(KL_MEASURES):
            ax = axes[i][j]
            g = df[(df.task == task) & (df.measure == f"{measure}_kl")]
            for m in [*methods, LIMIT]:
                gm = g[g.method == m]
                if gm.empty:
                    continue
                steps = sorted(gm.step.unique())
                stats_ = [_ci(gm[gm.step == s].value.to_numpy()) for s in steps]
                mu = np.array([s[0] for s in stats_])
                hw = np.array([s[1] for s in stats_])
                ls = "--" if m == LIMIT else "-"
                ax.plot(steps, mu, ls, marker="o" if m != LIMIT else None, ms=3, color=COLOURS.get(m), label=LABELS.get(m, m))
                ax.fill_between(steps, mu - hw, mu + hw, color=COLOURS.get(m), alpha=0.15, lw=0)
            if i == 0:
                ax.set_title(task.replace("_", "-"))
            if j == 0:
                ax.set_ylabel(f"{ROW_TITLES[measure]}\nKL (nats)")
            if i == 2:
                ax.set_xlabel("time step t")
            ax.set_ylim(bottom=0)
            t_max = int(df[df.task == task].step.max())
            ax.set_xlim(-0.3, t_max + 0.3)
            ax.set_xticks(range(t_max + 1))
            ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.suptitle("KL(p̂ ‖ p) per step, mean ± 95% CI (lower is better)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def fb_figure(df: Any, path: Path, methods: tuple[str, ...]) -> Path:
    """False-Belief accuracy of the predicted human belief at the last step, not switched vs switched."""
    import matplotlib.pyplot as plt

    fb = df[df.measure.isin(["fb_accuracy", "fb_cond_accuracy"])]
    last = fb[fb.step == fb.step.max()]
    titles = {"fb_cond_accuracy": "per particle (vs the human's belief given that particle)",
              "fb_accuracy": "histogram argmax vs the true human belief"}
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), squeeze=False)
    for a, measure in enumerate(("fb_cond_accuracy", "fb_accuracy")):
        ax = axes[0][a]
        width = 0.8 / max(1, len(methods))
        for c, cond in enumerate(("not_switched", "switched")):
            for k, m in enumerate(methods):
                v = last[(last.measure == measure) & (last.condition == cond) & (last.method == m)].value.to_numpy()
                if v.size == 0:
                    continue
                mu, hw = _ci(v)
                ax.bar(c + (k - (len(methods) - 1) / 2) * width, mu, width, yerr=hw, color=COLOURS.get(m),
                       label=LABELS.get(m, m) if c == 0 else None, capsize=2)
        ax.axhline(0.5, color="0.5", ls=":", lw=1)
        ax.set_xticks([0, 1], ["(A) not switched", "(B) switched"])
        ax.set_ylim(0, 1.05)
        ax.set_ylabel("accuracy")
        ax.set_title(titles[measure], fontsize=9)
    axes[0][0].legend(fontsize=7, loc="lower left")
    fig.suptitle(f"False-Belief: where the human thinks the drill is (t = {int(fb.step.max())}), mean ± 95% CI")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


INFO = {1: "nothing", 2: "colour", 3: "colour + type"}


def pca_figure(latents: dict, path: Path, methods: tuple[str, ...], per_episode: int = 20) -> Path:
    """2-D PCA of the human-belief latents in Fetch-Tool, coloured by the information given."""
    import matplotlib.pyplot as plt

    ms = [m for m in methods if m in latents]
    fig, axes = plt.subplots(1, len(ms), figsize=(3.6 * len(ms), 3.6), squeeze=False)
    colours = {1: "tab:gray", 2: "tab:orange", 3: "tab:purple"}
    for j, m in enumerate(ms):
        pts = [(t, z[:per_episode]) for _, t, z in latents[m] if t in INFO]
        x = np.concatenate([z for _, z in pts])
        tt = np.concatenate([np.full(len(z), t) for t, z in pts])
        xc = x - x.mean(0)
        _, _, vt = np.linalg.svd(xc, full_matrices=False)
        y = xc @ vt[:2].T
        ax = axes[0][j]
        for t in INFO:
            sel = tt == t
            ax.scatter(y[sel, 0], y[sel, 1], s=5, alpha=0.5, color=colours[t], label=INFO[t])
        ax.set_title(LABELS.get(m, m), fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    axes[0][0].legend(fontsize=7, markerscale=2)
    fig.suptitle("Fetch-Tool: PCA of the simulated human's belief latents, by information given")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def sample_sheet(sheet: dict, path: Path, methods: tuple[str, ...]) -> Path:
    """Per method and step: the human's true view, 10 predicted human views, 10 decoded human beliefs."""
    import cv2

    pad = 4
    rows = []
    for m in [m for m in methods if m in sheet]:
        label = np.full((20, 21 * 64 + 2 * pad, 3), 235, np.uint8)
        cv2.putText(label, f"{LABELS.get(m, m)}: true human view | 10 human views (visual PT) | 10 human beliefs (belief PT)",
                    (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
        rows.append(label)
        for st in sheet[m]:
            gap = np.full((64, pad, 3), 255, np.uint8)
            tiles = [st["truth_view"], gap, *list(st["views"]), gap, *list(st["beliefs"])]
            tiles += [np.zeros((64, 64, 3), np.uint8)] * (10 - len(st["beliefs"]))
            row = np.concatenate(tiles, axis=1)
            cv2.putText(row, f"t={st['t']} {st['message'][:14]}", (2, 60), cv2.FONT_HERSHEY_SIMPLEX, 0.3,
                        (255, 255, 0), 1, cv2.LINE_AA)
            rows.append(row)
    width = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0)), constant_values=255) for r in rows]
    img = np.concatenate(rows, axis=0)
    if not cv2.imwrite(str(path), img[:, :, ::-1]):
        raise OSError(f"could not write {path}")
    return path
