"""The report's figures, each as an SVG and a 300-dpi PNG (`FigureFiles`): per task a box plot of
the participant means per method (with significance brackets) and the per-step KL curves (mean
and 95% CI over participants; for a KL the seeded percentile bootstrap of
`study.analysis.bootstrap`, which never reaches below 0).

The y axis is logarithmic where the methods' means differ by a factor of `LOG_RATIO` or more
(so a method near 0 keeps a readable spread next to one 50 times larger), symmetric-log (linear
near 0) when such data also hold zeros, and linear, starting at 0, otherwise.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib import ticker  # noqa: E402
from matplotlib.colors import to_rgba  # noqa: E402
from scipy import stats as sps  # noqa: E402

from study import names  # noqa: E402
from study.analysis import apa  # noqa: E402
from study.analysis.bootstrap import bootstrap_ci, is_kl  # noqa: E402
from study.analysis.rm_results import RMAnalysis  # noqa: E402
from study.names import display  # noqa: E402

CURVE_MEASURES = ("human_belief_kl", "robot_belief_kl")
PNG_DPI = 300
WIDTH_IN = 6.5  # a two-column page width; the text stays at 8-9 pt when printed at this size
LOG_RATIO = 10.0
#: written into every figure file's metadata: how a later report knows the file is its own
MARKER = "leapt-study report"
STYLE = {"font.size": 9, "axes.labelsize": 9, "xtick.labelsize": 8, "ytick.labelsize": 8,
         "legend.fontsize": 8, "axes.spines.top": False, "axes.spines.right": False,
         "svg.fonttype": "path", "svg.hashsalt": MARKER}  # fixed ids: the same data give the same SVG


@dataclass(frozen=True)
class FigureFiles:
    """One figure as SVG and PNG bytes, with the y-axis scale of each panel: (panel, "linear" |
    "log" | "symlog"), the panel named by its measure ("" for a one-panel figure)."""

    svg: bytes
    png: bytes
    scales: tuple[tuple[str, str], ...]


def step_curves(df: pd.DataFrame, task: str, measure: str) -> pd.DataFrame:
    """Mean and 95% CI over participants per method x step (episodes averaged first): the
    percentile bootstrap for a KL (study.analysis.bootstrap), the t interval otherwise."""
    sub = df[(df["task"] == task) & (df["measure"] == measure)]
    per = sub.groupby(["method", "step", "participant"])["value"].mean().reset_index()
    out = []
    for (m, s), g in per.groupby(["method", "step"]):
        v = g["value"].to_numpy(float)
        n, mean = len(v), float(v.mean())
        if is_kl(measure):
            lo, hi = bootstrap_ci(v, f"{task}/{measure}/{m}/step {s}")
        else:
            half = float(sps.t.ppf(0.975, n - 1) * v.std(ddof=1) / math.sqrt(n)) if n > 1 else 0.0
            lo, hi = mean - half, mean + half
        out.append({"method": m, "step": s, "n": n, "mean": mean, "lo": lo, "hi": hi})
    return pd.DataFrame(out)


def choose_scale(groups: list[np.ndarray]) -> tuple[str, float]:
    """The y scale for groups of values drawn on one axis: ("log", 0) when the largest group
    mean is at least LOG_RATIO times the smallest positive one and every value is > 0,
    ("symlog", threshold) when such data hold zeros (linear below a tenth of the smallest
    positive group mean's power of ten), else ("linear", 0)."""
    groups = [g[np.isfinite(g)] for g in (np.asarray(x, float) for x in groups)]
    values = np.concatenate([g for g in groups if g.size] or [np.zeros(0)])
    means = [float(g.mean()) for g in groups if g.size]
    positive = [m for m in means if m > 0]
    if values.size == 0 or values.min() < 0 or not positive or max(means) < LOG_RATIO * min(positive):
        return "linear", 0.0
    if values.min() > 0:
        return "log", 0.0
    return "symlog", float(10 ** (math.floor(math.log10(min(positive))) - 1))


def _apply_scale(ax: plt.Axes, scale: tuple[str, float]) -> None:
    """Set the y scale (after the data are drawn); log axes get plain tick labels (0.1, 1, 10),
    at 1, 2 and 5 per decade where the data span 3 decades or less."""
    kind, threshold = scale
    if kind == "linear":
        return
    if kind == "log":
        ax.set_yscale("log")
    else:
        ax.set_yscale("symlog", linthresh=threshold, linscale=0.5)
    low = threshold if kind == "symlog" else max(ax.dataLim.y0, 1e-300)
    subs = (1.0, 2.0, 5.0) if math.log10(max(ax.dataLim.y1, low) / low) <= 3 else (1.0,)
    ax.yaxis.set_major_locator(ticker.LogLocator(subs=subs) if kind == "log" else
                               ticker.SymmetricalLogLocator(linthresh=threshold, base=10, subs=subs))
    ax.yaxis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(ticker.NullFormatter())


def _finish_axis(ax: plt.Axes, scale: tuple[str, float]) -> None:
    """A KL axis never shows values below 0: a linear or symmetric-log axis starts at 0."""
    if scale[0] != "log":
        ax.set_ylim(bottom=0.0)


def render(fig: plt.Figure, scales: tuple[tuple[str, str], ...], marker: str = MARKER) -> FigureFiles:
    """Save a figure as SVG and 300-dpi PNG (no date in either, so the same data give the same
    files) and close it; `marker` names the command that wrote it in both files' metadata."""
    svg, png = io.BytesIO(), io.BytesIO()
    with plt.rc_context(STYLE):
        fig.savefig(svg, format="svg", bbox_inches="tight", metadata={"Creator": marker, "Date": None})
        fig.savefig(png, format="png", dpi=PNG_DPI, bbox_inches="tight", metadata={"Software": marker})
    plt.close(fig)
    return FigureFiles(svg.getvalue(), png.getvalue(), scales)


def box_plot(res: RMAnalysis, ylabel: str) -> tuple[plt.Figure, tuple[str, float]]:
    """Box plot per method, each participant's paired points, brackets for significant pairs;
    the figure and its y scale."""
    wide = res.prepared.wide
    conds = list(wide.columns)
    data = [wide[c].to_numpy(float) for c in conds]
    scale = choose_scale(data)
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(WIDTH_IN, 3.6))
        boxes = ax.boxplot(data, positions=range(len(conds)), widths=0.5, showfliers=False,
                           patch_artist=True, medianprops={"color": "black"})
        for j, patch in enumerate(boxes["boxes"]):
            patch.set(facecolor=to_rgba(names.hex_colour(conds[j], j), 0.35), edgecolor="black")
        jitter = np.random.default_rng(0).uniform(-0.08, 0.08, size=wide.shape)
        xs = np.arange(len(conds)) + jitter
        for i in range(wide.shape[0]):
            ax.plot(xs[i], wide.iloc[i].to_numpy(), color="0.6", lw=0.7, alpha=0.6, zorder=1)
        for j in range(len(conds)):
            ax.scatter(xs[:, j], data[j], s=14, color=names.hex_colour(conds[j], j), zorder=2,
                       edgecolors="black", linewidths=0.3)
        _apply_scale(ax, scale)
        _brackets(ax, res, conds, np.concatenate(data))
        ax.set_xticks(range(len(conds)), [display(c) for c in conds])
        ax.set_ylabel(f"{display(ylabel)} (participant mean)")
        _finish_axis(ax, scale)
    return fig, scale


def box_figure(res: RMAnalysis, ylabel: str) -> FigureFiles:
    """:func:`box_plot` as SVG and PNG."""
    fig, scale = box_plot(res, ylabel)
    return render(fig, (("", scale[0]),))


def _brackets(ax: plt.Axes, res: RMAnalysis, conds: list[str], values: np.ndarray) -> None:
    """Stacked significance brackets for the pairs significant after adjustment, spaced evenly
    in the axis' own scale (so also on a log axis)."""
    tr = ax.yaxis.get_transform()
    inv = tr.inverted()

    def fwd(v: float) -> float:
        return float(tr.transform(np.array([[v]]))[0, 0])

    def back(u: float) -> float:
        return float(inv.transform(np.array([[u]]))[0, 0])

    shown = values[values > 0] if ax.get_yscale() == "log" else values
    top, bottom = fwd(float(np.nanmax(shown))), fwd(float(np.nanmin(shown)))
    step = 0.09 * ((top - bottom) or 1.0)
    level = top + step
    for c in sorted((c for c in res.posthoc if c.significant),
                    key=lambda c: abs(conds.index(c.b) - conds.index(c.a))):
        x1, x2 = conds.index(c.a), conds.index(c.b)
        low, high = back(level), back(level + step / 3)
        ax.plot([x1, x1, x2, x2], [low, high, high, low], c="black", lw=0.9)
        ax.text((x1 + x2) / 2, high, apa.stars(c.p_adj), ha="center", va="bottom", fontsize=8)
        level += step


def curve_plot(df: pd.DataFrame, task: str,
               methods: list[str]) -> tuple[plt.Figure, tuple[tuple[str, str], ...]] | None:
    """Per-step KL curves (mean and 95% CI band over participants), one panel per recorded KL
    measure; the figure and each panel's y scale (None without any KL measure)."""
    measures = [m for m in CURVE_MEASURES if (df["measure"] == m).any()]
    if not measures:
        return None
    scales = []
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(1, len(measures), figsize=(WIDTH_IN, 2.9), squeeze=False,
                                 layout="constrained")
        for ax, meas in zip(axes[0], measures, strict=True):
            cur = step_curves(df, task, meas)
            scale = choose_scale([cur.loc[cur["method"] == m, ["mean", "lo", "hi"]].to_numpy().ravel()
                                  for m in methods])
            for j, m in enumerate(methods):
                c = cur[cur["method"] == m].sort_values("step")
                color = names.hex_colour(m, j)
                ax.plot(c["step"], c["mean"], color=color, label=display(m), lw=1.4)
                ax.fill_between(c["step"], c["lo"], c["hi"], color=color, alpha=0.2, lw=0)
            _apply_scale(ax, scale)
            ax.xaxis.set_major_locator(ticker.MaxNLocator(integer=True))
            ax.set_xlabel("Step")
            ax.set_ylabel(display(meas))
            _finish_axis(ax, scale)
            scales.append((display(meas), scale[0]))
        fig.legend(*axes[0][0].get_legend_handles_labels(), loc="outside upper center",
                   ncol=len(methods), frameon=False)
    return fig, tuple(scales)


def curve_figure(df: pd.DataFrame, task: str, methods: list[str]) -> FigureFiles | None:
    """:func:`curve_plot` as SVG and PNG."""
    made = curve_plot(df, task, methods)
    return None if made is None else render(*made)
