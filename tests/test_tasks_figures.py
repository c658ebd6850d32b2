"""The evaluation's qualitative figures are the task's to declare (`Task.evaluation_figures`): the
first task of a run that has them gets the latent PCA and the sample sheet, drawn with its title,
its levels and its sheet episode; a task without them gets neither."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from toy_task import ToyBall

from study.evaluation.figures import pca_figure
from study.evaluation.run import EvalConfig, evaluate, figure_task
from study.tasks import REGISTRY, task_class
from study.tasks.types import EvaluationFigures

TOY_FIGURES = EvaluationFigures(title="Toy-Ball: the human's latents before and after the answer",
                                levels={1: "nothing said", 2: "colour answered"}, sheet_hidden="colour 1")


class ToyWithFigures(ToyBall):
    """The toy task with figures of its own."""

    name = "toy_figures"
    seed_key = 41
    evaluation_figures = TOY_FIGURES


@pytest.fixture
def toys(monkeypatch):
    monkeypatch.setitem(REGISTRY, "toy_ball", "toy_task:ToyBall")
    monkeypatch.setitem(REGISTRY, "toy_figures", f"{__name__}:ToyWithFigures")


class Sampler:
    """Draws classes uniformly; its images carry the class in their pixels and its human stream has
    latents (the `leapt.live.LiveBelief` interface the evaluation reads)."""

    def __init__(self, k: int, n: int = 4) -> None:
        self.k, self.n = k, n
        self.reset(0)

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)
        self.human: dict = {}

    def observe(self, step: dict, human: dict | None = None) -> dict:
        self.classes = self.rng.integers(self.k, size=self.n)
        self.human = {"particles": {"h": self.rng.standard_normal((self.n, 3)).astype(np.float32)}}
        return {}

    def _img(self, n: int | None) -> np.ndarray:
        return np.broadcast_to(self.classes[: n or self.n, None, None, None].astype(np.uint8),
                               (n or self.n, 64, 64, 3)).copy()

    def sample_world(self, n: int | None = None) -> dict:
        return {"world_image": self._img(n)}

    def predict_human_view(self, pose: np.ndarray, n: int | None = None) -> dict:
        return {"robot_image": self._img(n)}

    def predict_human_belief(self, n: int | None = None) -> dict:
        return {"world_image": self._img(n)}


class PixelClassifier:
    def predict(self, images: np.ndarray) -> np.ndarray:
        return np.asarray(images)[:, 0, 0, 0].astype(int)


def _run(tasks: tuple[str, ...], out) -> dict:
    cfg = EvalConfig(tasks=tasks, methods=("sampler",), episodes=2, particles=4, seed=0, out=out, progress=False)
    return evaluate(cfg, lambda name, task: {"sampler": Sampler(len(task.label_classes))},
                    lambda name: {"world": PixelClassifier(), "ego": PixelClassifier()})


def test_the_figure_task_is_the_first_that_declares_figures(toys):
    assert task_class("fetch_tool").evaluation_figures is not None  # the paper's, declared by the task
    assert figure_task(("table_assembly", "false_belief", "fetch_tool")) == "fetch_tool"
    assert figure_task(("toy_figures", "fetch_tool")) == "toy_figures"
    assert figure_task(("toy_ball", "table_assembly")) is None


def test_a_task_without_figures_gets_no_pca_or_sample_sheet(toys, tmp_path):
    res = _run(("toy_ball",), tmp_path)
    assert {p.name for p in res["figures"]} == {"results_kl.png"}


def test_a_task_with_figures_gets_them_from_its_own_declaration(toys, tmp_path):
    res = _run(("toy_ball", "toy_figures"), tmp_path)
    assert {p.name for p in res["figures"]} == {"results_kl.png", "results_pca.png", "results_samples.png"}


def test_the_pca_figure_draws_the_tasks_title_and_levels(tmp_path):
    rng = np.random.default_rng(0)
    latents = {"sampler": [(e, t, rng.standard_normal((8, 3))) for e in range(2) for t in range(3)]}

    def draw(figures: EvaluationFigures, name: str) -> bytes:
        return pca_figure(latents, tmp_path / name, ("sampler",), figures).read_bytes()

    same = draw(TOY_FIGURES, "a.png")
    assert draw(TOY_FIGURES, "b.png") == same  # the drawing is deterministic ...
    assert draw(replace(TOY_FIGURES, title="another title"), "c.png") != same  # ... and shows the title
    assert draw(replace(TOY_FIGURES, levels={1: "nothing said", 2: "told"}), "d.png") != same  # and the labels
