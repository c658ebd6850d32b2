"""Known-answer methods through a whole session: the numbers in results.csv are the KLs they must be.

A participant of the smoke protocol runs with reference "methods" in place of the trained models
(the LiveBelief interface, as in test_evaluate.py): one samples the Bayes posterior of what the
participant has communicated, one samples uniformly. Their samples are stratified (every histogram
exact), their images carry the class in their pixels and a pixel classifier reads it back, so the
session's DV must be exactly 0 for the oracle and exactly KL(s_ε(u) ‖ s_ε(p)) for the uniform one,
step by step, for every task. Real tasks, participants, dialogue and results writer.
"""

from __future__ import annotations

import csv
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from oracle import _counts

from study.evaluation import metrics
from study.session import levels as session
from study.session.protocol.load import load_protocol

ROOT = Path(__file__).resolve().parents[1]
N = 120  # 120 · p is an integer for every belief these episodes reach (1/13 excepted: see below)
MODES = {"leapt_transformer": "oracle", "leapt_gru": "oracle", "baseline_s": "uniform", "baseline_d": "uniform"}


class ReferenceMethod:
    """Samples classes from the step's Bayes belief (oracle) or uniformly; images carry the class.
    Every belief it was shown is kept in `SEEN`, in the order the session asked."""

    def __init__(self, mode: str, *args, **kwargs) -> None:
        self.mode = mode
        self.reset(0)

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def observe(self, step: dict, human: dict | None = None) -> dict:
        p = np.asarray(step["robot_belief"], float)
        SEEN.append((self.mode, p))
        self.classes = self.rng.permutation(np.repeat(np.arange(p.size), _counts(sampled(self.mode, p), N)))
        return {}

    def _img(self, n: int | None) -> np.ndarray:
        k = N if n is None else n
        return np.broadcast_to(self.classes[:k, None, None, None].astype(np.uint8), (k, 64, 64, 3)).copy()

    def sample_world(self, n: int | None = None) -> dict:
        return {"world_image": self._img(n)}

    def predict_human_view(self, pose, n: int | None = None) -> dict:
        return {"robot_image": self._img(n)}

    def predict_human_belief(self, n: int | None = None) -> dict:
        return {"world_image": self._img(n)}


SEEN: list[tuple[str, np.ndarray]] = []


def sampled(mode: str, p: np.ndarray) -> np.ndarray:
    return p / p.sum() if mode == "oracle" else np.full(p.size, 1.0 / p.size)


def expected_kl(mode: str, p: np.ndarray) -> float:
    """The SPEC §5 score of N stratified samples of `mode` against the truth p, by hand."""
    labels = np.repeat(np.arange(p.size), _counts(sampled(mode, p), N))
    return metrics.kl(metrics.histogram(labels, p.size), p)


class PixelClassifier:
    def predict(self, images: np.ndarray) -> np.ndarray:
        return np.asarray(images)[:, 0, 0, 0].astype(int)


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> list[dict]:
    mp = pytest.MonkeyPatch()
    models = SimpleNamespace(models=dict(MODES), perspective=None)
    mp.setattr(session, "task_models", lambda task, methods, checkpoints, preset=None: models)
    mp.setattr(session, "classifier", lambda task, view, checkpoints: PixelClassifier())
    mp.setattr(session, "LiveBelief", ReferenceMethod)
    out = tmp_path_factory.mktemp("oracle")
    protocol = out / "smoke.toml"
    protocol.write_text((ROOT / "protocols" / "smoke.toml").read_text().replace("particles = 8", f"particles = {N}"))
    SEEN.clear()
    found = []
    try:
        for index, pid in enumerate(("S01", "S02")):  # S02 answers with errors and coarse answers
            session.run_participant(session.Job(load_protocol(protocol), str(out), index, checkpoints="unused"))
            with (out / "parts" / f"{pid}.csv").open() as f:
                found += list(csv.DictReader(f))
    finally:
        mp.undo()
    return found


def test_oracle_and_uniform_score_their_known_kl_in_results_csv(run):
    rows = [r for r in run if r["measure"] != "human_belief_consistent"]
    # one observe() per (participant, task, episode, step, method), in the order of the rows
    steps = [(r["participant"], r["task"], r["episode"], r["step"], r["method"]) for r in rows]
    groups = list(dict.fromkeys(steps))
    assert len(groups) == len(SEEN) == 2 * 4 * (5 + 10)
    truth = dict(zip(groups, SEEN, strict=True))
    uniform_kls = []
    for r, key in zip(rows, steps, strict=True):
        mode, p = truth[key]
        assert mode == MODES[r["method"]]
        want = expected_kl(mode, p)
        assert float(r["value"]) == pytest.approx(want, abs=1e-5), (key, r["measure"], r["value"], want)
        if mode == "oracle":
            assert want < 0.01  # only the rounding of N · p (Table-Assembly's thirteenths)
        elif not np.allclose(p, p.mean()):  # where the truth is not uniform itself
            uniform_kls.append(want)
    assert uniform_kls and min(uniform_kls) > 0.05 and max(uniform_kls) > 1.0  # the uniform method is told apart
