"""Uncertainty on the target figures: a 95 % bootstrap CI over an evaluation's episodes, resampled
within each hidden state of the balanced test plan, and a verdict that says "undecided" where
the interval straddles the target.

Every target figure of `study.evaluation.targets` is a ratio of sums over episodes (a mean over
rows, or a share of (episode, step) pairs) or a difference of two such ratios, so each episode
contributes a numerator and a denominator per term and a bootstrap draw only re-weights
episodes. Resampling within hidden states keeps each draw as balanced as the plan itself.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from study.evaluation.episode import LIMIT

BOOTSTRAP_DRAWS = 2000
LEVEL = 0.95


@dataclass
class Terms:
    """One figure over the episodes of one task: sum of sign * num / den over its terms, where
    each term's num and den are per-episode sums (arrays aligned with `episodes`)."""

    episodes: np.ndarray  # episode ids
    strata: np.ndarray  # the hidden state of each episode
    parts: list[tuple[float, np.ndarray, np.ndarray]]

    def value(self, weights: np.ndarray) -> np.ndarray:
        """The figure under episode `weights` (draws x episodes): one value per draw."""
        out = np.zeros(weights.shape[0])
        for sign, num, den in self.parts:
            d = weights @ den
            with np.errstate(invalid="ignore", divide="ignore"):
                out += sign * np.where(d > 0, (weights @ num) / d, np.nan)  # NaN: no episode of the term drawn
        return out


def _per_episode(g: pd.DataFrame, episodes: np.ndarray, mask: pd.Series) -> tuple[np.ndarray, np.ndarray]:
    sel = g[mask]
    num = sel.groupby("episode").value.sum().reindex(episodes, fill_value=0.0).to_numpy(float)
    den = sel.groupby("episode").value.size().reindex(episodes, fill_value=0).to_numpy(float)
    return num, den


def wins(wide: pd.DataFrame, contenders: Sequence[str], baselines: Sequence[str]) -> pd.Series | None:
    """Per row of `wide` (one column per method), whether the better of the `contenders` (the
    non-baseline methods) is below every baseline; None unless `wide` holds every contender,
    every baseline and the exact sampler (and there is at least one of each)."""
    if not contenders or not baselines or not all(c in wide.columns for c in (*contenders, *baselines, LIMIT)):
        return None
    best = wide[list(contenders)].min(axis=1)
    return wide[list(baselines)].gt(best, axis=0).all(axis=1)  # a NaN baseline is no win


def figure_terms(df: pd.DataFrame, contenders: Sequence[str], baselines: Sequence[str]) -> dict[str, Terms]:
    """The per-episode terms of every target figure of one evaluation's tidy rows (the keys of
    `study.evaluation.targets.target_figures`; `contenders` and `baselines` name the methods:
    `leapt.methods.CONTENDERS`, `leapt.methods.BASELINES`)."""
    out: dict[str, Terms] = {}
    for task, per_task in df.groupby("task"):
        # a stratum is a cell of the test block: its condition and hidden state (rows without a
        # hidden-state column, from older runs, are resampled within their condition)
        cells = per_task.groupby("episode")[[c for c in ("condition", "hidden") if c in per_task]].first()
        episodes = cells.index.to_numpy()
        strata = cells.astype(str).agg("|".join, axis=1).to_numpy()
        bp = per_task[per_task.measure == "belief_pt_kl"]
        if len(bp):
            lim = _per_episode(bp, episodes, bp.method == LIMIT)
            for m in contenders:
                if (bp.method == m).any():
                    out[f"{task}/gap/{m}"] = Terms(episodes, strata, [(1.0, *_per_episode(bp, episodes, bp.method == m)),
                                                                      (-1.0, *lim)])
            wide = bp.pivot_table(index=["episode", "step"], columns="method", values="value")
            won = wins(wide[wide[LIMIT] > 0], contenders, baselines) if LIMIT in wide.columns else None
            if won is not None and len(won):
                by_ep = won.astype(float).groupby(level="episode")
                num = by_ep.sum().reindex(episodes, fill_value=0.0).to_numpy(float)
                den = by_ep.size().reindex(episodes, fill_value=0).to_numpy(float)
                out[f"{task}/wins"] = Terms(episodes, strata, [(1.0, num, den)])
        fb = per_task[per_task.measure == "fb_cond_accuracy"]
        if len(fb):
            last = fb[fb.step == fb.step.max()]
            for (cond, m), g in last.groupby(["condition", "method"]):
                out[f"{task}/fb/{cond}/{m}"] = Terms(episodes, strata, [(1.0, *_per_episode(g, episodes, g.value.notna()))])
    return out


def bootstrap_weights(strata: np.ndarray, draws: int, seed: int) -> np.ndarray:
    """Episode weights (draws x episodes): each draw resamples, with replacement, as many episodes
    of each hidden state as the plan holds of it."""
    rng = np.random.default_rng(seed)
    w = np.zeros((draws, len(strata)))
    for s in sorted(set(strata)):
        idx = np.flatnonzero(strata == s)
        picks = idx[rng.integers(len(idx), size=(draws, len(idx)))]
        np.add.at(w, (np.repeat(np.arange(draws), len(idx)), picks.ravel()), 1.0)
    return w


def bootstrap_draws(df: pd.DataFrame, contenders: Sequence[str], baselines: Sequence[str],
                    draws: int = BOOTSTRAP_DRAWS, seed: int = 0) -> dict[str, tuple[float, np.ndarray]]:
    """Every target figure of one evaluation: its value and `draws` bootstrap values."""
    out = {}
    weights: dict[bytes, np.ndarray] = {}  # one set of draws per task: its figures share the strata
    for key, terms in figure_terms(df, contenders, baselines).items():
        cache = "\0".join(terms.strata).encode()
        if cache not in weights:
            weights[cache] = bootstrap_weights(terms.strata, draws, seed)
        out[key] = (float(terms.value(np.ones((1, len(terms.episodes))))[0]), terms.value(weights[cache]))
    return out


def interval(values: np.ndarray, level: float = LEVEL) -> tuple[float, float]:
    """The percentile interval of bootstrap `values`."""
    a = (1 - level) / 2
    values = values[np.isfinite(values)]
    return float(np.quantile(values, a)), float(np.quantile(values, 1 - a))


@dataclass(frozen=True)
class Target:
    """A target: the figure must be at most (``upper``) or at least (not ``upper``) `bound`."""

    bound: float
    upper: bool


def verdict(target: Target | None, mean: float, low: float, high: float) -> str:
    """"met" where the whole CI is on the target's side, "missed by x" where the whole CI is
    beyond it, "undecided" where the CI straddles it."""
    if target is None:
        return "(no target)"
    ok_all = high <= target.bound if target.upper else low >= target.bound
    bad_all = low > target.bound if target.upper else high < target.bound
    if ok_all:
        return "met"
    if bad_all:
        by = (mean - target.bound) if target.upper else (target.bound - mean)
        return f"missed by {by:.3f}" if by < 0.01 else f"missed by {by:.2f}"
    return "undecided"
