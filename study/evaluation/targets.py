"""The science issue's targets, computed from `leapt-study evaluate` results, and their spread
over training seeds (one results.csv per seed: mean ± sd).

- belief-PT gap: each LEAPT model's mean belief-PT KL over steps and episodes minus the
  exact-sampler limit's (targets: ≤ 0.2 Fetch-Tool and False-Belief, ≤ 0.5 Table-Assembly);
- LEAPT wins: among the (episode, step) pairs where the Bayes belief has more than one class
  (the exact-sampler row is > 0 there), the share where the better LEAPT model's belief-PT KL is
  below both baselines' (target ≥ 80 %);
- False-Belief per-stream accuracy at the last step, switched and not switched (LEAPT ≥ 0.95,
  baselines < 0.6 when switched).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from study.evaluation.episode import LIMIT  # the exact-sampler row
from study.names import METHODS
from study.tasks import task_class

LEAPT = tuple(m for m in METHODS if m.startswith("leapt_"))
BASELINES = tuple(m for m in METHODS if m.startswith("baseline_"))
WIN_TARGET = 0.8
FB_LEAPT, FB_BASELINE = 0.95, 0.6


def target_figures(df: pd.DataFrame) -> dict[str, float]:
    """The target figures of one evaluation (its tidy rows), keyed ``task/figure``."""
    out: dict[str, float] = {}
    bp = df[df.measure == "belief_pt_kl"]
    for task, g in bp.groupby("task"):
        limit = g[g.method == LIMIT].value.mean()
        for m in LEAPT:
            if (g.method == m).any():
                out[f"{task}/gap/{m}"] = float(g[g.method == m].value.mean() - limit)
        wide = g.pivot_table(index=["episode", "step"], columns="method", values="value")
        if all(c in wide.columns for c in (*LEAPT, *BASELINES, LIMIT)):
            multi = wide[wide[LIMIT] > 0]
            if len(multi):
                best = multi[list(LEAPT)].min(axis=1)
                wins = (best < multi["baseline_s"]) & (best < multi["baseline_d"])
                out[f"{task}/wins"] = float(wins.mean())
    fb = df[(df.measure == "fb_cond_accuracy")]
    if len(fb):
        for task, per_task in fb.groupby("task"):
            last = per_task[per_task.step == per_task.step.max()]
            for (cond, m), g in last.groupby(["condition", "method"]):
                out[f"{task}/fb/{cond}/{m}"] = float(g.value.mean())
    return out


def gap_target(task: str) -> float:
    """The task's target for belief-PT KL minus the exact-sampler limit (`Task.gap_target`)."""

    return task_class(task).gap_target


def _missed(by: float) -> str:
    # a miss under 0.01 keeps its third decimal: "missed by 0.00" would read as met
    return f"missed by {by:.3f}" if by < 0.01 else f"missed by {by:.2f}"


def _verdict(key: str, mean: float) -> str:
    task, kind, *rest = key.split("/")
    if kind == "gap":
        target = gap_target(task)
        return "met" if mean <= target else _missed(mean - target)
    if kind == "wins":
        return "met" if mean >= WIN_TARGET else _missed(WIN_TARGET - mean)
    cond, method = rest
    if method in LEAPT:
        return "met" if mean >= FB_LEAPT else _missed(FB_LEAPT - mean)
    if cond == "switched":
        return "met" if mean < FB_BASELINE else _missed(mean - FB_BASELINE + 1e-9)
    return "(no target)"


def targets_markdown(results: list[pd.DataFrame], labels: list[str] | None = None) -> str:
    """A table of every target figure: mean ± sd over the given evaluations (one per seed)."""
    figs = [target_figures(df) for df in results]
    keys = sorted(set().union(*figs))
    labels = labels or [f"run {i + 1}" for i in range(len(figs))]
    lines = ["| figure | " + " | ".join(labels) + " | mean ± sd | target |",
             "|" + " --- |" * (len(figs) + 3)]
    for k in keys:
        vals = np.array([f.get(k, np.nan) for f in figs], dtype=float)
        mean = float(np.nanmean(vals))
        sd = float(np.nanstd(vals, ddof=1)) if np.isfinite(vals).sum() > 1 else float("nan")
        per = " | ".join("–" if not np.isfinite(v) else f"{v:.3f}" for v in vals)
        spread = f"{mean:.3f} ± {sd:.3f}" if np.isfinite(sd) else f"{mean:.3f}"
        lines.append(f"| {k} | {per} | {spread} | {_verdict(k, mean)} |")
    return "\n".join(lines)


def kl_markdown(results: list[pd.DataFrame], methods: tuple[str, ...] = (*LEAPT, *BASELINES, LIMIT)) -> str:
    """Mean KL over steps and episodes per task × measure × method: mean ± sd over evaluations."""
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
