"""The counted exact signed-rank p-value with ties or zeros is SciPy's permutation-test p-value."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats as sps

from study.analysis.signed_rank import exact_p_with_ties, null_counts, scipy_uses_permutation


def tied_differences(rng: np.random.Generator, n: int) -> np.ndarray:
    """n paired differences on a coarse grid (ties and zeros likely, as per-episode counts give)."""
    return rng.integers(-3, 4, size=n).astype(float) * rng.choice([0.5, 1.0])


@pytest.mark.parametrize("seed", range(40))
def test_the_counted_p_is_scipys_permutation_p(seed):
    rng = np.random.default_rng(seed)
    d = tied_differences(rng, int(rng.integers(3, 11)))
    if not (d != 0).any() or not scipy_uses_permutation(d):
        d = np.array([1.0, 1.0, -2.0, 0.0, 3.0])  # tied and zero: the case counted
    want = sps.wilcoxon(d, zero_method="wilcox", alternative="two-sided", method=sps.PermutationMethod()).pvalue
    assert exact_p_with_ties(d) == pytest.approx(float(want), rel=1e-12, abs=1e-15)


def test_the_null_counts_are_the_subset_sums():
    counts = null_counts(np.array([2, 3, 3]))  # doubled ranks 1, 1.5, 1.5
    assert counts.sum() == 8
    # subsets of {2, 3, 3}: 0, 2, 3, 3, 5, 5, 6, 8
    assert {s: int(c) for s, c in enumerate(counts) if c} == {0: 1, 2: 1, 3: 2, 5: 2, 6: 1, 8: 1}


def test_which_samples_scipy_answers_by_permutation():
    assert scipy_uses_permutation(np.array([1.0, 1.0, 2.0]))  # a tie
    assert scipy_uses_permutation(np.array([0.0, 1.0, 2.0]))  # a zero
    assert not scipy_uses_permutation(np.array([1.0, 2.0, 3.0]))  # SciPy's exact distribution
    assert not scipy_uses_permutation(np.r_[np.ones(14), 2.0])  # more than 13: the normal approximation
