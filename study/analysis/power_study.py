"""`leapt-study power DIR`: the power of a study design, simulated from the mixed model of a
finished study (`study.analysis.power`), per task: a table (text and CSV) and a power-curve
figure (SVG and 300-dpi PNG) with the Monte-Carlo 95% intervals.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from study.analysis import apa, cost  # noqa: E402
from study.analysis.mixed import MixedFit  # noqa: E402
from study.analysis.power import OMNIBUS, PowerModel, PowerRow, power_curve, seconds  # noqa: E402
from study.analysis.report import method_order  # noqa: E402
from study.analysis.report_figures import STYLE, WIDTH_IN, FigureFiles, render  # noqa: E402
from study.analysis.report_load import load_results, load_session  # noqa: E402
from study.analysis.report_mixed import fit_task  # noqa: E402
from study.errors import UserError  # noqa: E402
from study.names import display  # noqa: E402

MARKER = "leapt-study power"  #: in the figures' metadata: how a later run knows its own files
CSV_FIELDS = ("task", "participants", "test", "hits", "simulations", "power", "ci95_low", "ci95_high")
TARGET = 0.8  # the conventional power, drawn as a dashed line


@dataclass
class TaskPower:
    """One task: the fitted model the studies were drawn from and the power of every test."""

    task: str
    fit: MixedFit
    model: PowerModel
    rows: list[PowerRow]


def fit_models(folder: Path, padjust: str) -> list[tuple[str, MixedFit]]:
    """The mixed model of every task of a finished study (a task whose model cannot be fitted
    is refused: a simulation needs it)."""
    session = load_session(folder)
    df = load_results(folder, session)
    methods = method_order(list(session.methods))
    fits = []
    for task in session.tasks:
        fit = fit_task(df, task, methods, session.dv, padjust)
        if isinstance(fit, str):
            raise UserError(f"{folder}: task {task}: {fit}; power cannot be simulated without it.")
        fits.append((task, fit))
    return fits


def study_power(folder: Path, sizes: list[int], sims: int, seed: int, alpha: float = 0.05,
                padjust: str = "bonf", bar: Any = None) -> list[TaskPower]:
    """Fit every task's mixed model, then simulate `sims` studies of each size from it; `bar`
    (a tqdm bar) counts the sizes simulated."""
    fits = fit_models(folder, padjust)
    progress: Callable[[], None] | None = None
    if bar is not None:
        bar.total = len(sizes) * len(fits)
        bar.refresh()
        progress = bar.update
    models = [PowerModel.from_fit(fit) for _, fit in fits]
    cost.announce(f"{sims:,} simulated studies x {len(sizes)} sizes x {len(fits)} task(s)",
                  sum(seconds(sizes, sims, m) for m in models))
    return [TaskPower(task, fit, model, power_curve(model, sizes, sims, seed, alpha, padjust, stream=i,
                                                    progress=progress))
            for i, ((task, fit), model) in enumerate(zip(fits, models, strict=True))]


def test_label(test: str) -> str:
    """'omnibus' or 'LEAPT-GRU – Baseline-S'."""
    if test == OMNIBUS:
        return "omnibus (RM-ANOVA)"
    a, b = test.split(" - ")
    return f"{display(a)} – {display(b)}"


def model_line(tp: TaskPower) -> str:
    """The fitted model the studies were drawn from, in one line."""
    m = tp.model
    means = ", ".join(f"{display(c)} {v:.3f}" for c, v in zip(m.conditions, m.means, strict=True))
    return (f"drawn from: means {means}; variances participant {m.var_subject:.4g}, episode "
            f"{m.var_episode:.4g}, residual {m.var_residual:.4g}; {m.episodes} episode(s) per participant")


def text_table(results: list[TaskPower], alpha: float, padjust: str) -> str:
    """Per task: one row per test, one column per number of participants, 'power [CI]'."""
    out = []
    for tp in results:
        sizes = sorted({r.participants for r in tp.rows})
        tests = list(dict.fromkeys(r.test for r in tp.rows))
        cell = {(r.test, r.participants): f"{r.power:.2f} [{apa.bounded(r.ci95_low)}, {apa.bounded(r.ci95_high)}]"
                for r in tp.rows}
        sims = tp.rows[0].simulations
        out += [f"{display(tp.task)}: power by simulation ({sims:,} studies per size; alpha = "
                f"{apa.bounded(alpha, 3).rstrip('0')}, pairs {apa.PADJUST_NAMES.get(padjust, padjust)}-adjusted)",
                f"  {model_line(tp)}",
                apa.text_table(["test", *(f"n = {n}" for n in sizes)],
                               [[test_label(t), *(cell[(t, n)] for n in sizes)] for t in tests]), ""]
    out.append("Power = share of simulated studies with p (adjusted for the pairs) < alpha; "
               "[95% Wilson interval of that share].")
    return "\n".join(out) + "\n"


def csv_text(results: list[TaskPower]) -> str:
    """Every row as CSV (one per task x participants x test)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CSV_FIELDS, lineterminator="\n")
    w.writeheader()
    for tp in results:
        for r in tp.rows:
            d = asdict(r)
            w.writerow({"task": tp.task, **{k: (f"{v:.6f}" if isinstance(v, float) else v)
                                            for k, v in d.items()}})
    return buf.getvalue()


def figure(results: list[TaskPower]) -> FigureFiles:
    """Power curves per task: the omnibus test (black) and each pair, with their 95% bands."""
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(1, len(results), figsize=(WIDTH_IN, 3.2), squeeze=False,
                                 sharey=True, layout="constrained")
        for ax, tp in zip(axes[0], results, strict=True):
            tests = list(dict.fromkeys(r.test for r in tp.rows))
            for j, test in enumerate(tests):
                rs = sorted((r for r in tp.rows if r.test == test), key=lambda r: r.participants)
                x = np.array([r.participants for r in rs])
                colour = "black" if test == OMNIBUS else plt.get_cmap("tab10")(j - 1)
                ax.plot(x, [r.power for r in rs], marker="o", ms=3, color=colour,
                        lw=1.8 if test == OMNIBUS else 1.1, label=test_label(test))
                ax.fill_between(x, [r.ci95_low for r in rs], [r.ci95_high for r in rs], color=colour,
                                alpha=0.15, lw=0)
            ax.axhline(TARGET, color="0.5", lw=0.8, ls="--")
            ax.set_ylim(0, 1.02)
            ax.set_xticks(sorted({r.participants for r in tp.rows}))
            ax.set_xlabel("Participants")
            ax.set_title(display(tp.task), fontsize=9)
        axes[0][0].set_ylabel("Power")
        handles, labels = axes[0][0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncol=2, frameon=False)
    return render(fig, (("", "linear"),), marker=MARKER)


def ours(path: Path) -> bool:
    """Whether `path` holds what an earlier `leapt-study power` wrote."""
    try:
        with open(path, "rb") as f:
            head = f.read(4096)
    except OSError:
        return False
    return head.startswith(",".join(CSV_FIELDS).encode()) or MARKER.encode() in head
