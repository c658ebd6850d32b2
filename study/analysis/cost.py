"""What an analysis will cost, said before it runs when that is more than a few seconds, and the
bound on the size of a within factor.

The figures are measured on the project's 2-core machine (bench/stats_levels.py and
bench/power.py print them); they are estimates to within a factor of about 2.
"""

from __future__ import annotations

import sys

#: a within factor with more levels is refused unless --max-levels allows it
MAX_LEVELS = 50
#: an analysis expected to take longer than this says so first
NOTICE_S = 3.0
PAIR_S = 0.004  # per pair of conditions: paired t, Wilcoxon signed-rank and the Bayes factor
CELL_S = 2e-7  # per subject x condition cell: sums of squares, sphericity, Friedman ranks
MIXED_OBS_S = 3e-4  # per observation of a mixed-model fit (statsmodels MixedLM, REML)


def pairs(k: int) -> int:
    """The number of pairwise comparisons of k conditions."""
    return k * (k - 1) // 2


def rm_seconds(n: int, k: int) -> float:
    """The expected time of the repeated-measures analysis of n subjects x k conditions."""
    return PAIR_S * pairs(k) + CELL_S * n * k * max(k, 1)


def mixed_seconds(n_obs: int) -> float:
    """The expected time of one mixed-model fit."""
    return MIXED_OBS_S * n_obs


def duration(seconds: float) -> str:
    """'about 12 s', 'about 3 min'."""
    return f"about {seconds:.0f} s" if seconds < 120 else f"about {seconds / 60:.0f} min"


def announce(what: str, seconds: float) -> None:
    """One line on stderr before a long computation: what it is and how long it takes."""
    if seconds > NOTICE_S:
        print(f"leapt-study: {what}; this takes {duration(seconds)}", file=sys.stderr, flush=True)
