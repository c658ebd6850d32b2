"""The evaluation's figures: KL per step, False-Belief accuracy, the latents' PCA and the sample sheet
(the last two of the task that declares them, `Task.evaluation_figures`)."""

from __future__ import annotations

from collections import ChainMap
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from study import names
from study.evaluation.episode import KL_MEASURES, LIMIT
from study.tasks import task_names
from study.tasks.types import EvaluationFigures

if TYPE_CHECKING:
    import pandas as pd

Latents = dict[str, list[tuple[int, int, np.ndarray]]]  # method -> (episode, t, [N, D]) of the figure task
Sheet = dict[str, list[dict]]  # method -> per step: the true view, predicted views and beliefs

#: per method (live views of the method registry) and the exact sampler: label and colour
LABELS: Mapping[str, str] = ChainMap({LIMIT: "exact sampler (N)"}, names.METHOD_DISPLAY)
COLOURS: Mapping[str, str] = ChainMap({LIMIT: "0.4"}, names.METHOD_HEX)
ROW_TITLES = {"robot_belief": "robot belief", "visual_pt": "visual PT", "belief_pt": "belief PT"}


def _ci(values: np.ndarray) -> tuple[float, float]:
    """Mean and the half width of a 95% t interval over episodes."""
    from scipy import stats

    v = np.asarray(values, dtype=float)
    if v.size < 2:
        return float(v.mean()), 0.0
    return float(v.mean()), float(stats.t.ppf(0.975, v.size - 1) * v.std(ddof=1) / np.sqrt(v.size))


def write_figures(rows: list[dict], latents: Latents, sheet: Sheet, out: Path, methods: tuple[str, ...],
                  figures: EvaluationFigures | None = None) -> list[Path]:
    """results_kl.png, results_false_belief.png, results_pca.png and results_samples.png (those the
    rows allow; the last two where a task's `figures` and its latents or sheet are given)."""
    import matplotlib

    matplotlib.use("Agg")
    import pandas as pd

    df = pd.DataFrame(rows)
    written = [kl_figure(df, out / "results_kl.png", methods)]
    if (df.measure == "fb_accuracy").any():
        written.append(fb_figure(df, out / "results_false_belief.png", methods))
    if latents and figures is not None:
        written.append(pca_figure(latents, out / "results_pca.png", methods, figures))
    if sheet:
        written.append(sample_sheet(sheet, out / "results_samples.png", methods))
    return written


def kl_figure(df: pd.DataFrame, path: Path, methods: tuple[str, ...]) -> Path:
    """The paper's figure: rows robot belief / visual PT / belief PT, columns tasks, a line per method."""
    import matplotlib.pyplot as plt

    tasks = [t for t in task_names() if t in set(df.task)]
    fig, axes = plt.subplots(3, len(tasks), figsize=(4.2 * len(tasks), 9), squeeze=False)
    for j, task in enumerate(tasks):
        for i, measure in enumerate(KL_MEASURES):
            ax = axes[i][j]
            g = df[(df.task == task) & (df.measure == f"{measure}_kl")]
            for m in [*methods, LIMIT]:
                gm = g[g.method == m]
                if gm.empty:
                    continue
                steps = sorted(gm.step.unique())
                stats_ = [_ci(gm[gm.step == s].value.to_numpy()) for s in steps]
                mu = np.array([s[0] for s in stats_])
                hw = np.array([s[1] for s in stats_])
                ls = "--" if m == LIMIT else "-"
                ax.plot(steps, mu, ls, marker="o" if m != LIMIT else None, ms=3, color=COLOURS.get(m), label=LABELS.get(m, m))
                ax.fill_between(steps, mu - hw, mu + hw, color=COLOURS.get(m), alpha=0.15, lw=0)
            if i == 0:
                ax.set_title(names.display(task), color=names.hex_colour(task))
            if j == 0:
                ax.set_ylabel(f"{ROW_TITLES[measure]}\nKL (nats)")
            if i == 2:
                ax.set_xlabel("time step t")
            ax.set_ylim(bottom=0)
            t_max = int(df[df.task == task].step.max())
            ax.set_xlim(-0.3, t_max + 0.3)
            ax.set_xticks(range(t_max + 1))
            ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.suptitle("KL(p̂ ‖ p) per step, mean ± 95% CI (lower is better)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def fb_figure(df: pd.DataFrame, path: Path, methods: tuple[str, ...]) -> Path:
    """False-Belief accuracy of the predicted human belief at the last step, not switched vs switched."""
    import matplotlib.pyplot as plt

    fb = df[df.measure.isin(["fb_accuracy", "fb_cond_accuracy"])]
    last = fb[fb.step == fb.step.max()]
    titles = {"fb_cond_accuracy": "per particle (vs the human's belief given that particle)",
              "fb_accuracy": "histogram argmax vs the true human belief"}
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), squeeze=False)
    for a, measure in enumerate(("fb_cond_accuracy", "fb_accuracy")):
        ax = axes[0][a]
        width = 0.8 / max(1, len(methods))
        for c, cond in enumerate(("not_switched", "switched")):
            for k, m in enumerate(methods):
                v = last[(last.measure == measure) & (last.condition == cond) & (last.method == m)].value.to_numpy()
                if v.size == 0:
                    continue
                mu, hw = _ci(v)
                ax.bar(c + (k - (len(methods) - 1) / 2) * width, mu, width, yerr=hw, color=COLOURS.get(m),
                       label=LABELS.get(m, m) if c == 0 else None, capsize=2)
        ax.axhline(0.5, color="0.5", ls=":", lw=1)
        ax.set_xticks([0, 1], ["(A) not switched", "(B) switched"])
        ax.set_ylim(0, 1.05)
        ax.set_ylabel("accuracy")
        ax.set_title(titles[measure], fontsize=9)
    axes[0][0].legend(fontsize=7, loc="lower left")
    fig.suptitle(f"False-Belief: where the human thinks the drill is (t = {int(fb.step.max())}), mean ± 95% CI")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


#: the PCA's colours, one per level of information in the task's order (then around again)
LEVEL_COLOURS = ("tab:gray", "tab:orange", "tab:purple", "tab:green", "tab:brown", "tab:pink", "tab:olive")


def pca_figure(latents: Latents, path: Path, methods: tuple[str, ...], figures: EvaluationFigures,
               per_episode: int = 20) -> Path:
    """2-D PCA of the figure task's human-belief latents, coloured by the information given by
    each step (`figures.levels`)."""
    import matplotlib.pyplot as plt

    levels = figures.levels
    ms = [m for m in methods if m in latents]
    fig, axes = plt.subplots(1, len(ms), figsize=(3.6 * len(ms), 3.6), squeeze=False)
    colours = {t: LEVEL_COLOURS[i % len(LEVEL_COLOURS)] for i, t in enumerate(levels)}
    for j, m in enumerate(ms):
        pts = [(t, z[:per_episode]) for _, t, z in latents[m] if t in levels]
        x = np.concatenate([z for _, z in pts])
        tt = np.concatenate([np.full(len(z), t) for t, z in pts])
        xc = x - x.mean(0)
        _, _, vt = np.linalg.svd(xc, full_matrices=False)
        y = xc @ vt[:2].T
        ax = axes[0][j]
        for t in levels:
            sel = tt == t
            ax.scatter(y[sel, 0], y[sel, 1], s=5, alpha=0.5, color=colours[t], label=levels[t])
        ax.set_title(LABELS.get(m, m), fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    axes[0][0].legend(fontsize=7, markerscale=2)
    fig.suptitle(figures.title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def sample_sheet(sheet: Sheet, path: Path, methods: tuple[str, ...]) -> Path:
    """Per method and step: the human's true view, 10 predicted human views, 10 decoded human beliefs."""
    import cv2

    pad = 4
    rows = []
    for m in [m for m in methods if m in sheet]:
        label = np.full((20, 21 * 64 + 2 * pad, 3), 235, np.uint8)
        cv2.putText(label, f"{LABELS.get(m, m)}: true human view | 10 human views (visual PT) | 10 human beliefs (belief PT)",
                    (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
        rows.append(label)
        for st in sheet[m]:
            gap = np.full((64, pad, 3), 255, np.uint8)
            tiles = [st["truth_view"], gap, *list(st["views"]), gap, *list(st["beliefs"])]
            tiles += [np.zeros((64, 64, 3), np.uint8)] * (10 - len(st["beliefs"]))
            row = np.concatenate(tiles, axis=1)
            cv2.putText(row, f"t={st['t']} {st['message'][:14]}", (2, 60), cv2.FONT_HERSHEY_SIMPLEX, 0.3,
                        (255, 255, 0), 1, cv2.LINE_AA)
            rows.append(row)
    width = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0)), constant_values=255) for r in rows]
    img = np.concatenate(rows, axis=0)
    if not cv2.imwrite(str(path), img[:, :, ::-1]):
        raise OSError(f"could not write {path}")
    return path
