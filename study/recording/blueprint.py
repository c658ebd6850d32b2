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

from study.recording.layout import APPLICATION_ID, BELIEFS, TIMELINE_STEP

EYE_POSITION, EYE_TARGET = (2.6, 0.3, 2.1), (0.0, 0.0, 0.75)  # the 3D view: from the side, clear of the walls


# ---- blueprint ----------------------------------------------------------------------------------
def _task_layout(task: str, methods: Sequence[str], query_gains: bool = False) -> rrb.Container:
    p = f"/{task}"
    cams = rrb.Horizontal(
        rrb.Spatial2DView(origin=f"{p}/cameras/robot", name="robot sees"),
        rrb.Spatial2DView(origin=f"{p}/cameras/human", name="human sees"),
        rrb.Spatial2DView(origin=f"{p}/cameras/world", name="world view"),
        rrb.Spatial3DView(origin=f"{p}/world", name="3D world",
                          eye_controls=rrb.EyeControls3D(position=EYE_POSITION, look_target=EYE_TARGET)),
        column_shares=[1, 1, 1, 1.6],
    )
    # Rows: robot belief, human belief. Columns: the truth, then each method.
    charts = [rrb.BarChartView(origin=f"{p}/truth/{measure}", name=f"truth · {measure}") for measure in BELIEFS[:1]]
    charts += [rrb.BarChartView(origin=f"{p}/methods/{m}/{BELIEFS[0]}", name=f"{m} · robot") for m in methods]
    charts += [rrb.BarChartView(origin=f"{p}/truth/{BELIEFS[1]}", name="truth · human_belief")]
    charts += [rrb.BarChartView(origin=f"{p}/methods/{m}/{BELIEFS[1]}", name=f"{m} · human") for m in methods]
    beliefs = rrb.Grid(*charts, grid_columns=1 + len(methods), name="beliefs")
    views = rrb.Horizontal(
        *[rrb.Spatial2DView(origin=f"{p}/methods/{m}/human_view", name=f"{m}: sampled human views") for m in methods],
        name="sampled human views",
    )
    bottom = rrb.Horizontal(
        rrb.TimeSeriesView(origin=f"{p}/metrics/kl/robot_belief", name="KL robot belief"),
        rrb.TimeSeriesView(origin=f"{p}/metrics/kl/human_belief", name="KL human belief"),
        rrb.TextLogView(origin=f"{p}/dialog", name="dialogue",
                        columns=rrb.TextLogColumns(text_log_columns=["loglevel", "body"])),
        rrb.TextDocumentView(origin=f"{p}/truth/classes", name="classes"),
        *([rrb.BarChartView(origin=f"{p}/robot/query_gain", name="query gains (nats)"),
           rrb.TextDocumentView(origin=f"{p}/robot/queries", name="queries")] if query_gains else []),
        column_shares=[2, 2, 2, 1, 1.5, 1] if query_gains else [2, 2, 2, 1],
    )
    return rrb.Vertical(cams, beliefs, views, bottom, row_shares=[1.3, 1.6, 0.9, 1.1], name=task)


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
