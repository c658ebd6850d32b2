"""The measures of SPEC §5: smoothed label histograms, KL against the ground truth, diagnostics.

Convention (derived from the SPEC's reference scores, see docs/EVALUATION.md): both the empirical
histogram p̂ and the ground truth p are smoothed with the same ε and renormalised,

    s_ε(q)_k = (q_k + ε) / (1 + K ε),      KL = Σ_k s_ε(p̂)_k log(s_ε(p̂)_k / s_ε(p)_k).

Smoothing only p̂ makes every sample on a class the truth rules out (p_k = 0) cost infinitely
much, so a single stray sample would swamp a whole curve; smoothing both keeps the score finite
(a sample on a ruled-out class costs about log(1/ε) ≈ 6.9 nats per unit of mass) and gives
exactly 0 for a sampler that puts all its mass where a one-hot truth does. This module is
numpy only.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

EPS = 1e-3  # the SPEC's histogram smoothing


def smooth(p: Sequence[float] | np.ndarray, eps: float = EPS) -> np.ndarray:
    """(p + ε) / (1 + Kε): a distribution with no zero bins (p must already sum to 1)."""
    p = np.asarray(p, dtype=float)
    if p.ndim != 1 or p.size == 0:
        raise ValueError(f"expected a 1-d distribution, got shape {p.shape}")
    if np.any(p < 0) or not np.isclose(p.sum(), 1.0, atol=1e-6):
        raise ValueError(f"not a distribution (negative entries or sum {p.sum():.6f} != 1)")
    if eps < 0:
        raise ValueError(f"eps must be >= 0, got {eps}")
    return (p + eps) / (1.0 + p.size * eps)


def histogram(labels: Sequence[int] | np.ndarray, n_classes: int, eps: float = EPS) -> np.ndarray:
    """Empirical distribution of integer `labels` over `n_classes`, ε-smoothed and renormalised."""
    labels = np.asarray(labels, dtype=int).ravel()
    if labels.size == 0:
        raise ValueError("histogram of no labels")
    if labels.min() < 0 or labels.max() >= n_classes:
        raise ValueError(f"labels must lie in [0, {n_classes}), got range [{labels.min()}, {labels.max()}]")
    counts = np.bincount(labels, minlength=n_classes).astype(float)
    return smooth(counts / counts.sum(), eps)


def kl(p_hat: Sequence[float] | np.ndarray, p: Sequence[float] | np.ndarray, eps: float = EPS) -> float:
    """D_KL(p̂ ‖ p) in nats with p smoothed by the same ε as p̂ (p̂ from :func:`histogram`).

    `p_hat` is taken as given (already smoothed by :func:`histogram`); `p` is the exact
    ground truth and may have zero bins, which are smoothed here. With eps=0 a zero in p under
    mass of p̂ gives +inf, the textbook value.
    """
    q = np.asarray(p_hat, dtype=float)
    ps = smooth(p, eps)
    if q.shape != ps.shape:
        raise ValueError(f"p_hat has {q.shape} bins but p has {ps.shape}")
    mass = q > 0  # 0 log 0 = 0
    with np.errstate(divide="ignore"):
        return float(np.sum(q[mass] * (np.log(q[mass]) - np.log(ps[mass]))))


def kl_of_labels(labels: Sequence[int] | np.ndarray, p: Sequence[float] | np.ndarray,
                 eps: float = EPS) -> float:
    """The SPEC §5 score: KL of the ε-smoothed histogram of `labels` against the truth `p`."""
    p = np.asarray(p, dtype=float)
    return kl(histogram(labels, p.size, eps), p, eps)


def distinct_classes(labels: Sequence[int] | np.ndarray) -> int:
    """How many different classes the samples fall on (mode coverage)."""
    return int(np.unique(np.asarray(labels, dtype=int)).size)


def consistent_share(labels: Sequence[int] | np.ndarray, truth_p: Sequence[float] | np.ndarray) -> float:
    """Share of samples on classes the truth allows (p > 0).

    Tells blur from ignoring the dialogue: a sampler that ignores an answer spreads mass onto
    ruled-out classes (share < 1), one that blurs within the allowed classes keeps share = 1
    while its KL stays high.
    """
    labels = np.asarray(labels, dtype=int).ravel()
    if labels.size == 0:
        raise ValueError("consistent_share of no labels")
    allowed = np.asarray(truth_p, dtype=float) > 0
    return float(allowed[labels].mean())


def belief_accuracy(predicted: Sequence[float] | np.ndarray, truth: Sequence[float] | np.ndarray) -> float:
    """False-Belief accuracy: 1.0 when the predicted belief's most likely side is the truth's.

    `predicted` is a distribution (e.g. a histogram of classified belief samples) or one row per
    episode (shape (E, K)); the accuracy is averaged over rows. A tie in the prediction counts
    as half right, so a sampler that cannot decide scores chance, not 0 or 1.
    """
    pred = np.atleast_2d(np.asarray(predicted, dtype=float))
    true = np.atleast_2d(np.asarray(truth, dtype=float))
    if pred.shape != true.shape:
        raise ValueError(f"predicted {pred.shape} and truth {true.shape} differ in shape")
    scores = []
    for row, t in zip(pred, true, strict=True):
        best = np.flatnonzero(np.isclose(row, row.max()))
        scores.append(float(np.isin(best, [int(np.argmax(t))]).sum()) / best.size)
    return float(np.mean(scores))


def expected_sampling_kl(n_support: int, n_samples: int) -> float:
    """Large-N expectation of the KL of an exact sampler: (K_support − 1) / (2N).

    2N·KL(p̂ ‖ p) → χ²_{K−1} for multinomial samples; the ε smoothing adds O(ε) on top.
    """
    return (n_support - 1) / (2.0 * n_samples)
