"""The science issue's targets, computed from `leapt-study evaluate` results, and their spread
over training seeds (one results.csv per seed: mean ± sd).

- belief-PT gap: each contender's (a method that is not a baseline: the LEAPT models) mean
  belief-PT KL over steps and episodes minus the exact-sampler limit's (targets: ≤ 0.2
  Fetch-Tool and False-Belief, ≤ 0.5 Table-Assembly);
- LEAPT wins: among the (episode, step) pairs where the Bayes belief has more than one class
  (the exact-sampler row is > 0 there), the share where the better contender's belief-PT KL is
  below every baseline's (target ≥ 80 %);
- False-Belief per-stream accuracy at the last step, switched and not switched (contenders
  ≥ 0.95, baselines < 0.6 when switched).

Which methods are baselines is their registry entries' say (`leapt.methods`: `baseline`), never
their names.

Each figure carries a 95 % bootstrap CI over episodes (`study.evaluation.uncertainty`); the
verdict is "met" or "missed" only where the CI of the mean over seeds lies wholly on one side of
the target, "undecided" where it straddles it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from leapt.methods import BASELINES, CONTENDERS
from study.evaluation.episode import LIMIT  # the exact-sampler row
from study.evaluation.uncertainty import (
    BOOTSTRAP_DRAWS,
    Target,
    bootstrap_draws,
    figure_terms,
    interval,
    verdict,
)
from study.tasks import task_class

WIN_TARGET = 0.8
FB_CONTENDER, FB_BASELINE = 0.95, 0.6  # per-stream accuracy: contenders at least, baselines (switched) below


def target_figures(df: pd.DataFrame) -> dict[str, float]:
    """The target figures of one evaluation (its tidy rows), keyed ``task/figure``: the per-episode
    terms of `study.evaluation.uncertainty.figure_terms` at equal episode weights, so the point
    figures and their bootstrap come from one computation."""
    return {key: float(terms.value(np.ones((1, len(terms.episodes))))[0])
            for key, terms in figure_terms(df, CONTENDERS, BASELINES).items()}


def gap_target(task: str) -> float:
    """The task's target for belief-PT KL minus the exact-sampler limit (`Task.gap_target`)."""

    return task_class(task).gap_target


def target_of(key: str) -> Target | None:
    """The target a figure ``task/kind/...`` is held to (None: reported without a target)."""
    task, kind, *rest = key.split("/")
    if kind == "gap":
        return Target(gap_target(task), upper=True)
    if kind == "wins":
        return Target(WIN_TARGET, upper=False)
    cond, method = rest
    if method in CONTENDERS:
        return Target(FB_CONTENDER, upper=False)
    if cond == "switched":
        return Target(FB_BASELINE - 1e-9, upper=True)  # "below 0.6": 0.6 itself misses
    return None


def _verdict(key: str, mean: float) -> str:
    """The verdict on a figure known without sampling error (its CI is the point itself)."""
    return verdict(target_of(key), mean, mean, mean)


@dataclass
class TargetRow:
    """One target figure over evaluations (one per training seed): each seed's value and 95 % CI,
    mean ± sd over seeds, the CI of that mean (episodes resampled in every seed) and the verdict."""

    key: str
    per_seed: list[tuple[float, float, float] | None]
    mean: float
    sd: float
    low: float
    high: float
    verdict: str
    seeds_met: int = 0  # seeds whose own CI is wholly on the target's side


def target_rows(results: list[pd.DataFrame], draws: int = BOOTSTRAP_DRAWS) -> list[TargetRow]:
    """Every target figure of the given evaluations, with its uncertainty and verdict."""
    per = [bootstrap_draws(df, CONTENDERS, BASELINES, draws, seed=i) for i, df in enumerate(results)]
    rows = []
    for key in sorted(set().union(*per)):
        have = [p[key] for p in per if key in p]
        values = np.array([v for v, _ in have])
        mean_draws = np.mean([d for _, d in have], axis=0)  # a draw with a NaN in any seed is dropped
        low, high = interval(mean_draws)
        mean = float(values.mean())
        sd = float(values.std(ddof=1)) if len(values) > 1 else float("nan")
        cells = [(p[key][0], *interval(p[key][1])) if key in p else None for p in per]
        met = sum(c is not None and verdict(target_of(key), *c) == "met" for c in cells)
        rows.append(TargetRow(key, cells, mean, sd, low, high, verdict(target_of(key), mean, low, high), met))
    return rows


def target_text(key: str) -> str:
    t = target_of(key)
    return "–" if t is None else f"{'≤' if t.upper else '≥'} {round(t.bound + (1e-9 if t.upper else 0), 3):g}"


def targets_markdown(results: list[pd.DataFrame], labels: list[str] | None = None) -> str:
    """A table of every target figure: each evaluation's value [95 % CI], mean ± sd over them, the
    CI of the mean, the target and the verdict."""
    rows = target_rows(results)
    labels = labels or [f"run {i + 1}" for i in range(len(results))]
    lines = ["| figure | " + " | ".join(labels) + " | mean ± sd | 95 % CI of the mean | target | verdict |",
             "|" + " --- |" * (len(labels) + 5)]
    for r in rows:
        per = " | ".join("–" if c is None else f"{c[0]:.3f} [{c[1]:.3f}, {c[2]:.3f}]" for c in r.per_seed)
        spread = f"{r.mean:.3f} ± {r.sd:.3f}" if np.isfinite(r.sd) else f"{r.mean:.3f}"
        lines.append(f"| {r.key} | {per} | {spread} | [{r.low:.3f}, {r.high:.3f}] | {target_text(r.key)} | {r.verdict} |")
    return "\n".join(lines)


def kl_markdown(results: list[pd.DataFrame], methods: tuple[str, ...] | None = None) -> str:
    """Mean KL over steps and episodes per task × measure × method (default: every registered
    method, then the exact sampler): mean ± sd over evaluations."""
    methods = (*CONTENDERS, *BASELINES, LIMIT) if methods is None else methods
    per = [df[df.measure.str.endswith("_kl")].groupby(["task", "measure", "method"]).value.mean() for df in results]
    table = pd.concat(per, axis=1)
    lines = ["| task | measure | " + " | ".join(methods) + " |", "|" + " --- |" * (len(methods) + 2)]
    for (task, measure), g in table.groupby(level=[0, 1]):
        cells = []
        for m in methods:
            if (task, measure, m) not in g.index:
                cells.append("–")
                continue
            v = g.loc[(task, measure, m)].to_numpy(dtype=float)
            v = v[np.isfinite(v)]
            cells.append(f"{v.mean():.3f} ± {v.std(ddof=1):.3f}" if len(v) > 1 else f"{v.mean():.3f}")
        lines.append(f"| {task} | {measure.removesuffix('_kl')} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m study.evaluation.targets results/evaluate_seed0/results.csv ...``: the target table."""
    import argparse

    ap = argparse.ArgumentParser(description="The science issue's targets over one or more evaluations (one per training seed).")
    ap.add_argument("csv", nargs="+", help="results.csv of `leapt-study evaluate`, one per seed")
    ap.add_argument("--kl", action="store_true", help="also the mean KL table, mean ± sd over the evaluations")
    args = ap.parse_args(argv)
    frames = [pd.read_csv(Path(p)) for p in args.csv]
    print(targets_markdown(frames, [Path(p).parent.name for p in args.csv]))
    if args.kl:
        print()
        print(kl_markdown(frames))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
