"""The report's figures as PNG bytes: per task a box plot of the participant means per method
(with significance brackets) and the per-step KL curves (mean and 95% CI over participants).
"""

from __future__ import annotations

import io
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from scipy import stats as sps  # noqa: E402

from study import names  # noqa: E402
from study.analysis import apa  # noqa: E402
from study.analysis.rm_results import RMAnalysis  # noqa: E402
from study.names import display  # noqa: E402

CURVE_MEASURES = ("human_belief_kl", "robot_belief_kl")


def step_curves(df: pd.DataFrame, task: str, measure: str) -> pd.DataFrame:
    """Mean and 95% CI over participants per method x step (episodes averaged first)."""
    sub = df[(df["task"] == task) & (df["measure"] == measure)]
    per = sub.groupby(["method", "step", "participant"])["value"].mean().reset_index()
    out = []
    for (m, s), g in per.groupby(["method", "step"]):
        v = g["value"].to_numpy(float)
        n, mean = len(v), float(v.mean())
        half = float(sps.t.ppf(0.975, n - 1) * v.std(ddof=1) / math.sqrt(n)) if n > 1 else 0.0
        out.append({"method": m, "step": s, "n": n, "mean": mean, "lo": mean - half,
                    "hi": mean + half})
    return pd.DataFrame(out)


def _png(fig: plt.Figure) -> bytes:
    """Render and close a figure."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def box_figure(res: RMAnalysis, title: str, ylabel: str) -> bytes:
    """Box plot per method, each participant's paired points, brackets for significant pairs."""
    wide = res.prepared.wide
    conds = list(wide.columns)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    ax.boxplot([wide[c].to_numpy() for c in conds], positions=range(len(conds)), widths=0.5,
               showfliers=False, medianprops={"color": "black"})
    rng = np.random.default_rng(0)
    jitter = rng.uniform(-0.08, 0.08, size=wide.shape)
    xs = np.arange(len(conds)) + jitter
    for i in range(wide.shape[0]):
        ax.plot(xs[i], wide.iloc[i].to_numpy(), color="0.6", lw=0.7, alpha=0.6, zorder=1)
    for j in range(len(conds)):
        ax.scatter(xs[:, j], wide.iloc[:, j], s=14, color=names.hex_colour(conds[j], j), zorder=2)
    _brackets(ax, res, conds, float(np.nanmax(wide.to_numpy())), float(np.ptp(wide.to_numpy())))
    ax.set_xticks(range(len(conds)), [display(c) for c in conds])
    ax.set_ylabel(f"{display(ylabel)} (participant mean)")
    ax.set_title(title)
    return _png(fig)


def _brackets(ax: plt.Axes, res: RMAnalysis, conds: list[str], top: float, span: float) -> None:
    """Stacked significance brackets for the pairs significant after adjustment."""
    step = 0.11 * (span or 1.0)
    level = top + step
    for c in sorted((c for c in res.posthoc if c.significant),
                    key=lambda c: abs(conds.index(c.b) - conds.index(c.a))):
        x1, x2 = conds.index(c.a), conds.index(c.b)
        ax.plot([x1, x1, x2, x2], [level, level + step / 3, level + step / 3, level], c="black",
                lw=0.9)
        ax.text((x1 + x2) / 2, level + step / 3, apa.stars(c.p_adj), ha="center", va="bottom",
                fontsize=8)
        level += step


def curve_figure(df: pd.DataFrame, task: str, methods: list[str], title: str) -> bytes | None:
    """Per-step KL curves (mean +- 95% CI over participants) for each recorded KL measure."""
    measures = [m for m in CURVE_MEASURES if (df["measure"] == m).any()]
    if not measures:
        return None
    fig, axes = plt.subplots(1, len(measures), figsize=(5.2 * len(measures), 3.6), squeeze=False)
    for ax, meas in zip(axes[0], measures, strict=True):
        cur = step_curves(df, task, meas)
        for j, m in enumerate(methods):
            c = cur[cur["method"] == m].sort_values("step")
            color = names.hex_colour(m, j)
            ax.plot(c["step"], c["mean"], color=color, label=display(m))
            ax.fill_between(c["step"], c["lo"], c["hi"], color=color, alpha=0.2, lw=0)
        ax.set_xlabel("step")
        ax.set_ylabel(display(meas))
        ax.set_title(f"{title}: {display(meas)}")
    axes[0][0].legend(fontsize=8)
    return _png(fig)
