"""Seeds come from a key each task declares (`Task.seed_key`), not from where it stands in the
registry: registering a task anywhere re-seeds no other, and two tasks with one key are refused."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pytest
from toy_task import ToyBall

from study.evaluation.episode import evaluate_episode
from study.evaluation.plans import episode_plan
from study.instrument.classifiers import render_set
from study.tasks import REGISTRY, make_task, seed_key, task_names

TOY = "toy_ball"
PROJECT = ("fetch_tool", "table_assembly", "false_belief")


class Clash(ToyBall):
    """The toy task again under another name, with Table-Assembly's key."""

    name = "toy_clash"
    seed_key = 1


class Keyless(ToyBall):
    name = "toy_keyless"
    seed_key = None  # type: ignore[assignment]  # what a task that forgot its key looks like


@contextmanager
def toy_first() -> Iterator[None]:
    """The toy task registered before every other task (the registry keeps its order)."""
    saved = dict(REGISTRY)
    REGISTRY.clear()
    REGISTRY.update({TOY: "toy_task:ToyBall", **saved})
    try:
        yield
    finally:
        REGISTRY.clear()
        REGISTRY.update(saved)


class _Seeds:
    """A method that only records the seeds the evaluation resets it with."""

    human: dict = {}

    def __init__(self, into: list) -> None:
        self.into = into

    def reset(self, seed: int | None = None) -> None:
        self.into.append(seed)

    def observe(self, step: dict, human: dict | None = None) -> dict:
        return {}

    def _images(self, n: int | None) -> np.ndarray:
        return np.zeros((n or 1, 64, 64, 3), np.uint8)

    def sample_world(self, n: int | None = None) -> dict:
        return {"world_image": self._images(n)}

    def predict_human_view(self, pose: np.ndarray, n: int | None = None) -> dict:
        return {"robot_image": self._images(n)}

    def predict_human_belief(self, n: int | None = None) -> dict:
        return {"world_image": self._images(n)}


class _FirstClass:
    def predict(self, images: np.ndarray) -> np.ndarray:
        return np.zeros(len(images), dtype=np.int64)


def seeds_of(name: str) -> dict:
    """Every seed the evaluation and the instrument derive for task `name`: its test plans (two
    seeds, two whole blocks), the methods' seeds in one episode and a classifier render set."""
    plans = [(p.reset_seed, p.hidden) for seed in (0, 5) for p in (episode_plan(name, e, seed) for e in range(16))]
    methods: list = []
    task, scratch = make_task(name), make_task(name)
    try:
        evaluate_episode(task, scratch, episode_plan(name, 1, 0), 1, {"a": _Seeds(methods), "b": _Seeds(methods)},
                         {"world": _FirstClass(), "ego": _FirstClass()}, n=2, seed=7)
    finally:
        task.close()
        scratch.close()
    images, labels = render_set(name, "world", 1, seed=4)
    return {"plans": plans, "methods": methods, "renders": (images.tobytes(), labels.tolist())}


def test_the_project_tasks_keep_the_keys_of_their_old_registry_positions():
    # Seeds were the registry position until keys were declared: these keys are those positions,
    # so every evaluation, test plan and classifier trained before reproduces.
    assert {name: seed_key(name) for name in PROJECT} == {"fetch_tool": 0, "table_assembly": 1, "false_belief": 2}


def test_every_registered_key_is_unique():
    with toy_first():
        keys = [seed_key(name) for name in task_names()]
        assert len(keys) == len(task_names()) == 4 and len(set(keys)) == 4


def test_a_task_registered_first_changes_no_other_tasks_seeds():
    before = {name: seeds_of(name) for name in PROJECT}
    with toy_first():
        assert task_names()[0] == TOY
        for name in PROJECT:
            assert task_names().index(name) == PROJECT.index(name) + 1  # every project task moved one down
            got = seeds_of(name)
            assert got == before[name], name
            # the seed its registry position would now give differs: the comparison would see a move
            moved = int(np.random.SeedSequence([0, 1000 + task_names().index(name), 0]).generate_state(1)[0])
            assert moved != got["plans"][0][0]


def test_a_key_two_tasks_declare_is_refused_naming_both(monkeypatch):
    monkeypatch.setitem(REGISTRY, "toy_clash", f"{__name__}:Clash")
    with pytest.raises(ValueError, match=r"tasks 'toy_clash' .* and 'table_assembly' .* both declare seed_key = 1"):
        episode_plan("toy_clash", 0, seed=0)
    with pytest.raises(ValueError, match=r"tasks 'table_assembly' .* and 'toy_clash' .* both declare seed_key = 1"):
        render_set("table_assembly", "world", 1, seed=0)
    assert seed_key("fetch_tool") == 0  # tasks whose key is their own are not held up


def test_a_task_without_a_key_is_refused_saying_what_to_add(monkeypatch):
    monkeypatch.setitem(REGISTRY, "toy_keyless", f"{__name__}:Keyless")
    with pytest.raises(ValueError, match=r"task 'toy_keyless' .* declares no seed_key; add `seed_key = <int>`"):
        episode_plan("toy_keyless", 0, seed=0)
