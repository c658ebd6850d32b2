"""Reference "methods" that check the measuring chain render → classifier → histogram → KL.

- the oracle draws classes from the exact ground-truth distribution and renders an image of each
  drawn class (a scratch task reset to a state of that class): its KL is sampling noise only,
  ≈ (K_support − 1) / (2N) (2N·KL → χ²_{K−1}), so ≈ 0.005 for two candidates and N = 100;
- the uniform one draws classes uniformly over all K classes: its KL is that of the uniform
  distribution against the truth, KL(s_ε(u) ‖ s_ε(p)) up to sampling noise.

A model's evaluation that scores worse than the oracle by more than this noise is measuring the
model, not the instrument.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from study.evaluation import metrics
from study.instrument.classifiers import Classifier, render_example
from study.tasks import Task, make_task

Sampler = Callable[[np.ndarray, int, np.random.Generator], np.ndarray]


def _counts(p: np.ndarray, n: int) -> np.ndarray:
    # Largest-remainder rounding of n·p: the closest integer histogram to p.
    raw = p * n
    counts = np.floor(raw).astype(int)
    order = np.argsort(-(raw - counts), kind="stable")
    counts[order[: n - counts.sum()]] += 1
    return counts


def oracle_classes(p: np.ndarray, n: int, rng: np.random.Generator, stratified: bool = False) -> np.ndarray:
    """n classes drawn i.i.d. from the truth p (stratified: exactly round(n·p) of each, shuffled)."""
    p = np.asarray(p, dtype=float)
    if stratified:
        return rng.permutation(np.repeat(np.arange(p.size), _counts(p, n)))
    return rng.choice(p.size, size=n, p=p / p.sum())


def uniform_classes(p: np.ndarray, n: int, rng: np.random.Generator, stratified: bool = False) -> np.ndarray:
    """n classes uniform over all classes, whatever the truth says."""
    return oracle_classes(np.full(len(p), 1.0 / len(p)), n, rng, stratified)


REFERENCE_METHODS: dict[str, Callable[..., np.ndarray]] = {"oracle": oracle_classes, "uniform": uniform_classes}


@dataclass
class ReferenceScore:
    """One reference method scored by the instrument on one truth."""

    method: str
    intended: np.ndarray  # the classes the method meant to show
    classified: np.ndarray  # what the classifier read from the renders
    kl: float  # SPEC §5 score of the classified labels
    kl_intended: float  # the same score of the intended labels (the instrument's error is the gap)
    distinct: int
    consistent_share: float
    instrument_accuracy: float  # classified == intended


def render_classes(task: Task, view: str, classes: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """An image of each class in `classes` (a fresh random state of that class each time)."""
    return np.stack([render_example(task, view, int(k), rng) for k in classes])


def score_reference(method: str, task_name: str, truth_p: np.ndarray, classifier: Classifier, n: int = 100,
                    seed: int = 0, stratified: bool = False, task: Task | None = None) -> ReferenceScore:
    """Run a reference method through the chain: sample classes, render, classify, score."""
    if method not in REFERENCE_METHODS:
        raise ValueError(f"unknown reference method {method!r}; expected one of {list(REFERENCE_METHODS)}")
    truth_p = np.asarray(truth_p, dtype=float)
    rng = np.random.default_rng(seed)
    intended = REFERENCE_METHODS[method](truth_p, n, rng, stratified)
    own = task is None
    task = task or make_task(task_name)
    try:
        images = render_classes(task, classifier.view, intended, rng)
    finally:
        if own:
            task.close()
    classified = classifier.predict(images)
    return ReferenceScore(
        method=method,
        intended=intended,
        classified=classified,
        kl=metrics.kl_of_labels(classified, truth_p),
        kl_intended=metrics.kl_of_labels(intended, truth_p),
        distinct=metrics.distinct_classes(classified),
        consistent_share=metrics.consistent_share(classified, truth_p),
        instrument_accuracy=float((classified == intended).mean()),
    )


# ---- named scenarios: truths produced by the real tasks --------------------------------------
def scenario_truth(name: str) -> np.ndarray:
    """The exact robot belief of a named scenario, produced by stepping the real task.

    fetch_tool:start        nothing said yet: uniform over the six tools
    fetch_tool:colour_brown after "colour = brown": 0.5 / 0.5 on brown cabinet and brown table
    fetch_tool:brown_table  after "colour = brown", "type = table": one tool
    """
    steps = {"fetch_tool:start": (), "fetch_tool:colour_brown": ("colour",),
             "fetch_tool:brown_table": ("colour", "type")}
    if name not in steps:
        raise ValueError(f"unknown scenario {name!r}; expected one of {list(steps)}")
    from study.tasks.fetch_tool import TOOLS

    task = make_task("fetch_tool")
    try:
        step = task.reset(0, instruction=TOOLS.index("brown_table"))
        step = task.step("idle", "none")  # the paper's episode: the robot asks nothing first
        for query in steps[name]:
            step = task.step("idle", query)
        return step.truth.robot_belief.copy()
    finally:
        task.close()
