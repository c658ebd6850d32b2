"""The Bayes-rational ground truth of a test episode: every hidden hypothesis replayed, the robot's
weight of each, and the marginal and conditional targets (and scores) built from them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from study.evaluation import metrics
from study.evaluation.plans import Record
from study.tasks.base import Task, TestPlan, Truth


@dataclass
class Hyp:
    """Per step: every hypothesis' label, human belief, human visibility and robot weight."""

    labels: np.ndarray  # [H]
    human: np.ndarray  # [H, K]
    visible: np.ndarray  # [H] bool
    weights: np.ndarray  # [H], p_R(h)


def hypothesis_truths(scratch: Task, plan: TestPlan, records: list[Record]) -> list[Hyp]:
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


def robot_weights(task_name: str, truth: Truth, labels: np.ndarray) -> np.ndarray:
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
