"""One test episode of the simulated-human evaluation (SPEC §5, paper §IV): every method's rows for
robot belief, visual and belief perspective taking.

Per task the test episodes run under the paper's test conditions
(:func:`study.evaluation.plans.episode_plan`); every method sees the same steps (the robot's policy
never depends on a method). At every step and for every method the N decoded samples are labelled
by the task's classifiers c(.) and compared with the Bayes-rational ground truth:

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
copy of the task replays the episode's actions, queries and answers
(:func:`study.evaluation.truths.hypothesis_truths`), which gives its label and its simulated human's belief. p_R(h) is the robot's exact belief.

Beside every KL are ``*_distinct`` (classes the N samples cover) and ``*_consistent`` (share on
classes the target allows). False-Belief adds ``fb_accuracy`` (argmax of the belief-PT histogram
vs argmax of ``truth.human_belief``) and ``fb_cond_accuracy`` (per human stream: its belief side
vs the side the conditional truth p_{B|r} gives for its robot particle). The pseudo-method
``bayes_limit`` holds the expected KL of an exact sampler, (K_support − 1) / (2N) (for
``belief_pt_true``: KL(s_ε(p_B) ‖ s_ε(truth.human_belief)), the best a robot with its information
can do); ``instrument`` holds the classifiers' accuracy on the step's true renders.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from study.evaluation import metrics
from study.evaluation.plans import Record, run_world
from study.evaluation.truths import (
    Hyp,
    conditional_accuracy,
    conditional_kl,
    conditional_targets,
    hypothesis_truths,
    targets,
)
from study.tasks import seed_key
from study.tasks.base import Task, TestPlan, Truth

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

    def observe(self, step: dict, human: dict | None = None) -> dict: ...

    def sample_world(self, n: int | None = None) -> dict: ...

    def predict_human_view(self, pose: np.ndarray, n: int | None = None) -> dict: ...

    def predict_human_belief(self, n: int | None = None) -> dict: ...


class ClassifierLike(Protocol):
    """A c(.): images [n, 64, 64, 3] uint8 -> class indices [n]."""

    def predict(self, images: np.ndarray) -> np.ndarray: ...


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


Row = Callable[[str, int, str, float], None]  # row(method, t, measure, value): one row of the episode


def evaluate_episode(task: Task, scratch: Task, plan: TestPlan, episode: int, methods: dict[str, MethodLike],
                     classifiers: dict[str, ClassifierLike], n: int, seed: int, keep_latents: bool = False,
                     keep_sheet: bool = False, human_inputs: str = "task") -> EpisodeOutput:
    """All measures of one test episode for every method (each method reset with its own seed)."""
    records = run_world(task, plan)
    hyps = hypothesis_truths(scratch, plan, records)
    k = len(task.label_classes)
    out = EpisodeOutput(rows=[])
    name = task.name

    def row(method: str, t: int, measure: str, value: float) -> None:
        out.rows.append({"task": name, "condition": plan.condition, "hidden": plan.hidden, "method": method,
                         "episode": episode, "step": t, "measure": measure, "value": float(value)})

    _reference_rows(row, records, hyps, classifiers, k, n)
    key = seed_key(name)
    for i, (m, lb) in enumerate(methods.items()):
        t0 = time.perf_counter()
        lb.reset(seed=int(np.random.SeedSequence([seed, key, episode, i]).generate_state(1)[0]))
        for t, (rec, hyp) in enumerate(zip(records, hyps, strict=True)):
            robot, views_img, belief_img, human = _sample(task, lb, rec, classifiers, n, human_inputs)
            _score(row, task, m, t, rec.step.truth, hyp, classifiers, robot, views_img, human, k)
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


def _reference_rows(row: Row, records: list[Record], hyps: list[Hyp], classifiers: dict[str, ClassifierLike],
                    k: int, n: int) -> None:
    """The rows no method changes, per step: the exact sampler's limit and the instrument."""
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


def _sample(task: Task, lb: MethodLike, rec: Record, classifiers: dict[str, ClassifierLike], n: int,
            human_inputs: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Feed the step to the method; its robot-belief labels, human-view images, human-belief images
    and human-belief labels."""
    hears = None if human_inputs == "task" else human_inputs == "dialogue"
    lb.observe(rec.arrays, human=None if human_inputs == "shared"
               else task.human_stream_inputs(rec.step, dialogue=hears))
    robot = classifiers["world"].predict(_images(lb.sample_world(n)))
    views_img = _images(lb.predict_human_view(rec.arrays["human_pose"], n), EGO_IMAGE)
    belief_img = _images(lb.predict_human_belief(n))
    human = classifiers["world"].predict(belief_img)
    return robot, views_img, belief_img, human


def _score(row: Row, task: Task, m: str, t: int, tr: Truth, hyp: Hyp, classifiers: dict[str, ClassifierLike],
           robot: np.ndarray, views_img: np.ndarray, human: np.ndarray, k: int) -> None:
    """The rows of method `m` at step `t`: KLs, diagnostics, conditional KL and False-Belief accuracy."""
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
