"""The default Rerun blueprint: how the viewer lays out a recording, one tab per task.

Each tab shows what the robot, the human and the world camera see and the 3D scene; the true
beliefs beside each method's; each method's sampled human views; the KL time series and the
dialogue. The blueprint is sent with every recording (`study.recording.writer`) and saved as an
`.rbl` file beside a study's recordings (`leapt-study view`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import rerun.blueprint as rrb

from study.names import display
from study.recording.layout import APPLICATION_ID, BELIEFS, TIMELINE_STEP

EYE_POSITION, EYE_TARGET = (2.6, 0.3, 2.1), (0.0, 0.0, 0.75)  # the 3D view: from the side, clear of the walls


# ---- blueprint ----------------------------------------------------------------------------------
NO_LEGEND = rrb.PlotLegend(visible=False)  # a bar chart's legend is its entity path; the KL plots have a key


def _cameras(p: str) -> rrb.Container:
    """What the robot, the human and the world camera see, and the 3D scene with the cameras'
    frusta (each image is logged once, for its 2D view)."""
    return rrb.Horizontal(
        rrb.Spatial2DView(origin=f"{p}/cameras/robot", name="robot sees"),
        rrb.Spatial2DView(origin=f"{p}/cameras/human", name="human sees"),
        rrb.Spatial2DView(origin=f"{p}/cameras/world", name="world view"),
        rrb.Spatial3DView(origin=f"{p}/world", name="3D world",
                          eye_controls=rrb.EyeControls3D(position=EYE_POSITION, look_target=EYE_TARGET)),
        column_shares=[1, 1, 1, 1.6],
    )


def _beliefs(p: str, methods: Sequence[str]) -> rrb.Container:
    """The class names (bar number -> class), then the truth and each method: robot belief
    above, human belief below."""
    charts = []
    for measure, short in zip(BELIEFS, ("robot", "human"), strict=True):
        charts.append(rrb.BarChartView(origin=f"{p}/truth/{measure}", name=f"truth · {short}",
                                       plot_legend=NO_LEGEND))
        charts += [rrb.BarChartView(origin=f"{p}/methods/{m}/{measure}", name=f"{display(m)} · {short}",
                                    plot_legend=NO_LEGEND) for m in methods]
    return rrb.Horizontal(
        rrb.TextDocumentView(origin=f"{p}/truth/classes", name="classes"),
        rrb.Grid(*charts, grid_columns=1 + len(methods)),
        column_shares=[0.6, 1 + len(methods)], name="beliefs",
    )


def _key(p: str, n_methods: int) -> rrb.View:
    """The KL plots' colour key: one labelled dot per method, in a fixed frame."""
    return rrb.Spatial2DView(origin=f"{p}/metrics/key", name="methods",
                             visual_bounds=rrb.VisualBounds2D(x_range=(-1.5, 1.5), y_range=(-0.7, n_methods - 0.3)))


def _task_layout(task: str, methods: Sequence[str], query_gains: bool = False) -> rrb.Container:
    p = f"/{task}"
    views = rrb.Horizontal(
        *[rrb.Spatial2DView(origin=f"{p}/methods/{m}/human_view", name=f"{display(m)} · sampled views")
          for m in methods],
        name="sampled human views",
    )
    kl = rrb.Horizontal(
        rrb.TimeSeriesView(origin=f"{p}/metrics/kl/robot_belief", name="KL robot belief", plot_legend=NO_LEGEND),
        rrb.TimeSeriesView(origin=f"{p}/metrics/kl/human_belief", name="KL human belief", plot_legend=NO_LEGEND),
        _key(p, len(methods)),
        column_shares=[2, 2, 0.9],
    )
    talk = [rrb.TextDocumentView(origin=f"{p}/dialog", name="dialogue")]
    if query_gains:
        talk += [rrb.BarChartView(origin=f"{p}/robot/query_gain", name="query gains (nats)", plot_legend=NO_LEGEND),
                 rrb.TextDocumentView(origin=f"{p}/robot/queries", name="queries")]
    bottom = rrb.Horizontal(
        rrb.Vertical(views, kl, row_shares=[0.9, 1.1]),
        rrb.Vertical(*talk, row_shares=[2, 1, 1] if query_gains else [1]),
        column_shares=[3, 1.1],
    )
    return rrb.Vertical(_cameras(p), _beliefs(p, methods), bottom, row_shares=[1.3, 1.6, 2.0], name=task)


def default_blueprint(methods: Sequence[str], tasks: Sequence[str]) -> rrb.Blueprint:
    """The layout a recording opens with: one tab per task; in each, what the robot, the human and
    the world camera see and the 3D scene; the true beliefs beside each method's; each method's
    sampled human views; the KL time series and the dialogue."""
    return _blueprint(methods, tasks)


def _blueprint(methods: Sequence[str], tasks: Sequence[str], query_gains: bool = False) -> rrb.Blueprint:
    if not tasks:
        raise ValueError("default_blueprint needs at least one task")
    return rrb.Blueprint(
        rrb.Tabs(*[_task_layout(t, methods, query_gains) for t in tasks], active_tab=0),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=TIMELINE_STEP),
        auto_views=False,
    )


def write_blueprint(path: str | Path, methods: Sequence[str], tasks: Sequence[str]) -> Path:
    """Save the default blueprint of a study as an `.rbl` file the viewer opens with the recordings."""
    path = Path(path)
    _blueprint(list(methods), list(tasks)).save(APPLICATION_ID, path)
    return path
