"""The SPEC §5 measures: hand computations, zero bins, and the SPEC's reference scores."""

import math

import numpy as np
import pytest

from study.evaluation import metrics
from study.evaluation.metrics import (
    belief_accuracy,
    consistent_share,
    distinct_classes,
    expected_sampling_kl,
    histogram,
    kl,
    kl_of_labels,
    smooth,
)

K = 6
UNIFORM6 = np.full(K, 1 / K)
BROWN = np.array([0.5, 0, 0.5, 0, 0, 0])  # fetch_tool after "colour = brown"
ONE = np.eye(K)[2]  # fetch_tool after "colour = brown", "type = table"


def test_histogram_hand_computed():
    # counts [2, 1, 0] of 3 → [2/3, 1/3, 0] + 0.1, over 1 + 3·0.1
    h = histogram([0, 0, 1], 3, eps=0.1)
    np.testing.assert_allclose(h, [(2 / 3 + 0.1) / 1.3, (1 / 3 + 0.1) / 1.3, 0.1 / 1.3])
    assert h.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(histogram([1, 1], 2, eps=0.0), [0.0, 1.0])


def test_kl_hand_computed_with_zero_bins():
    eps = 0.1
    q = histogram([0, 0, 1], 3, eps)  # p̂ has mass on class 1 ...
    p = np.array([0.5, 0.0, 0.5])  # ... where the truth is zero, and none on class 2 where it is not
    ps = [(0.5 + eps) / 1.3, eps / 1.3, (0.5 + eps) / 1.3]
    by_hand = sum(qi * math.log(qi / pi) for qi, pi in zip(q, ps, strict=True))
    assert kl(q, p, eps) == pytest.approx(by_hand, rel=1e-12)
    # Without smoothing the textbook values: +inf for mass on a zero of p, 0 log 0 = 0 otherwise.
    assert kl([0.5, 0.5, 0.0], p, eps=0.0) == math.inf
    assert kl([1.0, 0.0, 0.0], p, eps=0.0) == pytest.approx(math.log(2))
    assert kl([0.5, 0.0, 0.5], p, eps=0.0) == 0.0


def test_kl_identical_and_nonnegative():
    rng = np.random.default_rng(0)
    for _ in range(200):
        p = rng.dirichlet(np.ones(K) * 0.3)
        p[rng.random(K) < 0.4] = 0.0
        if p.sum() == 0:
            continue
        p /= p.sum()
        labels = rng.integers(K, size=int(rng.integers(1, 50)))
        assert kl_of_labels(labels, p) >= -1e-12  # Gibbs: both sides are proper distributions
        assert kl(smooth(p), p) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize(("labels", "truth", "spec"), [
    ([0] * 100, UNIFORM6, 1.75),  # collapse onto one of six consistent tools
    ([0] * 100, BROWN, 0.68),  # collapse onto one of two
    ([2] * 100, ONE, 0.0),  # the one tool: exactly 0
    ([1] * 100, BROWN, 6.86),  # collapse onto a tool the answer rules out
])
def test_spec_collapse_scores(labels, truth, spec):
    assert round(kl_of_labels(labels, truth), 2) == spec


def test_spec_inconsistent_score_needs_smoothing_p():
    # Smoothing p̂ only (the other convention) makes the ruled-out collapse infinite, not 6.86.
    q = histogram([1] * 100, K)
    with np.errstate(divide="ignore"):
        assert np.sum(q * np.log(q / BROWN)) == math.inf
    # Restricting the sum to p > 0 instead scores the exact one-hot sampler below 0, not 0.
    q = histogram([2] * 100, K)
    assert np.sum(q[ONE > 0] * np.log(q[ONE > 0] / ONE[ONE > 0])) < -1e-3
    assert kl_of_labels([2] * 100, ONE) == 0.0


@pytest.mark.parametrize(("truth", "spec", "stat"), [
    (UNIFORM6, 0.02, np.median),  # perfect sampler, 6 candidates (mean 0.025 = 5/200)
    (BROWN, 0.005, np.mean),  # 2 candidates (1/200)
    (ONE, 0.0, np.max),  # 1 candidate: every draw is the tool
])
def test_spec_perfect_sampler_scores(truth, spec, stat):
    rng = np.random.default_rng(1)
    scores = [kl_of_labels(rng.choice(K, 100, p=truth), truth) for _ in range(4000)]
    assert stat(scores) == pytest.approx(spec, abs=0.0025 if spec else 0.0)
    support = int((truth > 0).sum())
    assert np.mean(scores) == pytest.approx(expected_sampling_kl(support, 100), rel=0.1, abs=1e-12)


def test_distinct_and_consistent_share():
    assert distinct_classes([3, 3, 1, 5]) == 3
    assert consistent_share([0, 2, 2, 1], BROWN) == pytest.approx(0.75)
    assert consistent_share([0, 2], BROWN) == 1.0


def test_belief_accuracy():
    truth = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    pred = np.array([[0.9, 0.1], [0.6, 0.4], [0.5, 0.5]])  # right, wrong, tie
    assert belief_accuracy(pred, truth) == pytest.approx((1 + 0 + 0.5) / 3)
    assert belief_accuracy(histogram([1, 1, 0], 2), [0.0, 1.0]) == 1.0


@pytest.mark.parametrize(("call", "match"), [
    (lambda: histogram([], 3), "no labels"),
    (lambda: histogram([3], 3), r"\[0, 3\)"),
    (lambda: kl(histogram([0], 3), [0.5, 0.5]), "bins"),
    (lambda: smooth([0.5, 0.4]), "not a distribution"),
    (lambda: belief_accuracy([0.5, 0.5], [[1, 0], [0, 1]]), "shape"),
])
def test_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_default_smoothing_gives_the_spec_kl_of_a_wrong_one_hot():
    """SPEC §5 (ε = 1e-3): all N samples on one class when the truth is another class, K = 2:
    p̂ = (1+ε, ε)/(1+2ε), p = (ε, 1+ε)/(1+2ε), so KL = ((1+ε) − ε)/(1+2ε) · ln((1+ε)/ε) = ln((1+ε)/ε)/(1+2ε)."""
    eps = 1e-3
    want = np.log((1 + eps) / eps) / (1 + 2 * eps)
    assert metrics.kl_of_labels([0] * 50, [0.0, 1.0]) == pytest.approx(want, rel=1e-9)
    assert metrics.kl_of_labels([1] * 50, [0.0, 1.0]) == pytest.approx(0.0, abs=1e-12)
