"""The Rerun side of a study session: one `.rrd` per participant, its layout and its blueprint.

This is the only module of the project that imports rerun (SPEC §2). The layout (SPEC §6,
documented in docs/RECORDING.md) puts every entity under its task, because the tasks have
different worlds and belief classes and a participant does several tasks in one recording:

    /<task>/world/geoms/<geom>            Boxes3D / Capsules3D / Cylinders3D / Ellipsoids3D + Transform3D
    /<task>/world/cameras/<cam>           Transform3D + Pinhole; the frame beneath as  .../image
    /<task>/cameras/<cam>                 Image (robot, human, world)
    /<task>/dialog                        TextLog: query, answer, response time
    /<task>/truth/classes                 TextDocument (static): the belief classes, bar index -> name
    /<task>/truth/<measure>               BarChart (measure: robot_belief, human_belief)
    /<task>/methods/<method>/<measure>    BarChart
    /<task>/methods/<method>/human_view   Image: a mosaic of sampled human views
    /<task>/metrics/kl/<measure>/<method> Scalars
    /<task>/robot/query_gain              BarChart: an information-gain robot's expected gain per candidate query
    /<task>/robot/queries                 TextDocument (static): bar index -> query

Timelines: `step` (sequence, one global counter over the whole session) and `session_time`
(duration). `log_time` and `log_tick` are off and the recording id derives from study and
participant, so the same session gives the same entity data.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import time
import uuid
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from study import names
from study.errors import UserError

APPLICATION_ID = "leapt_study"
MEASURES = ("robot_belief", "human_belief")
CAMERA_NAMES = ("robot", "human", "world")
TIMELINE_STEP, TIMELINE_TIME = "step", "session_time"
MAX_VIEWS = 8  # views per mosaic: 8 x 64x64x3 per method and step keeps files small
TRUTH_COLOUR = (150, 150, 150)
EYE_POSITION, EYE_TARGET = (2.6, 0.3, 2.1), (0.0, 0.0, 0.75)  # the 3D view: from the side, clear of the walls
_POSE_DECIMALS = 6  # poses equal to 1 um / 1e-6 count as unchanged (no new transform logged)
LOOPBACK = "127.0.0.1"  # every viewer and server this project starts binds here only
STREAM_FLUSH_S = 30.0  # how long closing a streamed recording waits for the viewer


class RecordingError(UserError):
    """A recording file is torn, unreadable, or the rerun CLI is missing."""


def method_colour(method: str, index: int = 0) -> tuple[int, int, int]:
    """The colour of `method` in every chart (a palette colour for methods not in the paper)."""
    return names.rgb(method, index)


def recording_id(study: str, participant: str) -> str:
    """A recording id fixed by study and participant (a fresh random id would change the file)."""
    return str(uuid.uuid5(uuid.NAMESPACE_URL, f"leapt-study/{study}/{participant}"))


def dialog_entry(query_text: str, answer_label: str, response_time_s: float | None) -> dict:
    """The `dialog` argument of :meth:`SessionRecording.log_step` (texts as the person saw them)."""
    return {"query": query_text, "answer": answer_label, "response_time_s": response_time_s}


def mosaic(views: np.ndarray, max_views: int = MAX_VIEWS) -> np.ndarray:
    """Tile up to `max_views` images [N,H,W,3] into one grid image (rows of up to 4)."""
    views = np.asarray(views)
    if views.ndim != 4 or views.shape[-1] != 3 or len(views) == 0:
        raise ValueError(f"human views must be an array [N,H,W,3] with N >= 1, got shape {views.shape}")
    views = views[:max_views]
    n, h, w, _ = views.shape
    cols = min(4, n)
    rows = math.ceil(n / cols)
    out = np.zeros((rows * h, cols * w, 3), dtype=np.uint8)
    for i, v in enumerate(views):
        r, c = divmod(i, cols)
        out[r * h:(r + 1) * h, c * w:(c + 1) * w] = v
    return out


def _shape(geom: Mapping[str, Any]) -> Any:
    """The Rerun archetype of one snapshot geom, in the geom's own frame."""
    size, colour = np.asarray(geom["size"], float), np.round(np.asarray(geom["rgba"]) * 255).astype(np.uint8)
    kind = geom["type"]
    if kind == "box":
        return rr.Boxes3D(half_sizes=[size[:3]], colors=[colour], fill_mode="solid")
    if kind == "sphere":
        return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=[colour], fill_mode="solid")
    if kind == "ellipsoid":
        return rr.Ellipsoids3D(half_sizes=[size[:3]], colors=[colour], fill_mode="solid")
    if kind == "capsule":  # MuJoCo: radius, half-length along local z; Rerun: starts at the translation
        return rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], translations=[[0, 0, -size[1]]],
                             colors=[colour], fill_mode="solid")
    if kind == "cylinder":  # MuJoCo: radius, half-height along local z; Rerun: centred on z
        return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=[colour], fill_mode="solid")
    raise ValueError(f"geom {geom['name']!r}: type {kind!r} has no Rerun shape")


def _pose_key(pos: np.ndarray, quat: np.ndarray) -> tuple:
    return tuple(np.round(np.concatenate([pos, quat]), _POSE_DECIMALS).tolist())


def _property_values(value: Any) -> Any:
    """A value AnyValues can store: numbers, strings, bools and flat lists of them."""
    if isinstance(value, (str, bool, int, float)):
        return value
    if isinstance(value, (list, tuple)) and all(isinstance(v, (str, bool, int, float)) for v in value):
        return list(value)
    return str(value)


class SessionRecording:
    """One participant's recording, written to `path` while the session runs.

    `properties` must hold ``study`` and ``participant``; the rest (protocol checksum, code
    version, seeds ...) is stored as recording properties. A value that is a dict becomes its own
    property (e.g. ``seeds``). `methods` and `tasks` shape the default blueprint sent with the file.
    `clock` gives session time in seconds when :meth:`log_step` is not told it. With `stream` (a
    gRPC URL, see :func:`grpc_url`) everything is also streamed live to that viewer; the file is
    written either way.
    """

    def __init__(self, path: str | Path, properties: Mapping[str, Any], methods: Sequence[str],
                 tasks: Sequence[str], *, max_views: int = MAX_VIEWS,
                 clock: Callable[[], float] = time.monotonic, stream: str | None = None,
                 query_gains: bool = False, images: bool = True) -> None:
        """``images=False`` (protocol ``record = "beliefs"``) leaves out the camera images and the
        sampled human views: the dialogue, the 3D scene, the beliefs and the KL stay."""
        missing = [k for k in ("study", "participant") if k not in properties]
        if missing:
            raise UserError(f"recording properties lack {missing}; pass study and participant")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.methods, self.tasks = list(methods), list(tasks)
        self.max_views, self.images = max_views, images
        self._clock, self._t0 = clock, clock()
        study, participant = str(properties["study"]), str(properties["participant"])
        # A dedicated stream (not the global one) so several recordings can live in one process.
        # send_properties=False: the automatic properties hold the wall-clock start time.
        self.rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id(study, participant),
                                      send_properties=False)
        self.rec.set_log_time_enabled(False)
        self.rec.set_log_tick_enabled(False)
        # query_gains: the blueprint also shows an information-gain robot's gain per query
        blueprint = _blueprint(self.methods, self.tasks, query_gains)
        self._query_docs: set[str] = set()
        self.stream = stream
        if stream:  # two sinks: the file and the live viewer
            self.rec.set_sinks(rr.FileSink(self.path), rr.GrpcSink(stream), default_blueprint=blueprint)
        else:
            self.rec.save(self.path, default_blueprint=blueprint)
        self.rec.send_recording_name(f"{study} / {participant}")
        session = {k: _property_values(v) for k, v in properties.items() if not isinstance(v, Mapping)}
        session.update(methods=self.methods, tasks=self.tasks)
        self.rec.send_property("session", rr.AnyValues(**session))
        for key, value in properties.items():
            if isinstance(value, Mapping):
                # Field names carry the property's name: AnyValues fixes one type per field name
                # per process, so `seeds.participant` (int) must not be called `participant` (str).
                fields = {f"{key}.{k}": _property_values(v) for k, v in value.items()}
                self.rec.send_property(key, rr.AnyValues(**fields))
        self.global_step = 0
        self._task_static: set[str] = set()
        self._shape_keys: dict[str, tuple] = {}  # entity -> shape last logged (dynamic geoms)
        self._pose_keys: dict[str, tuple] = {}  # entity -> pose last logged
        self._closed = False

    # ---- per task, once ---------------------------------------------------------------------
    def _log_task_static(self, task: str, classes: Sequence[str], snapshot: Mapping[str, Any]) -> None:
        p, rec = f"/{task}", self.rec
        rec.log(f"{p}/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rows = "\n".join(f"| {i} | {c} |" for i, c in enumerate(classes))
        rec.log(f"{p}/truth/classes", rr.TextDocument(f"| bar | class |\n| --- | --- |\n{rows}",
                                                      media_type="text/markdown"), static=True)
        for i, m in enumerate(self.methods):
            colour = method_colour(m, i)
            for measure in MEASURES:
                rec.log(f"{p}/metrics/kl/{measure}/{m}", rr.SeriesLines(names=[m], colors=[colour]), static=True)
        for cam, c in snapshot["cameras"].items():
            w, h = c["resolution"]
            # A pinhole cannot be orthographic; such a camera (table_assembly's world view) gets a
            # nominal 40 degree frustum so that it still shows where it is and what it looks at.
            fov = math.radians(40.0 if c["orthographic"] else c["fovy"])
            rec.log(f"{p}/world/cameras/{cam}", rr.Pinhole(fov_y=fov, aspect_ratio=w / h, resolution=[w, h],
                                                           camera_xyz=rr.ViewCoordinates.RUB,
                                                           image_plane_distance=0.15), static=True)
        self._task_static.add(task)

    # ---- per step -----------------------------------------------------------------------------
    def _log_world(self, task: str, snapshot: Mapping[str, Any]) -> None:
        p, rec = f"/{task}/world", self.rec
        seen = set()
        for g in snapshot["geoms"]:
            ent = f"{p}/geoms/{g['name']}"
            seen.add(ent)
            pose = _pose_key(g["pos"], g["quat"])
            if g["static"]:  # on the world body: cannot move, logged once
                if ent not in self._pose_keys:
                    rec.log(ent, _shape(g), rr.Transform3D(translation=g["pos"], quaternion=g["quat"]), static=True)
                    self._pose_keys[ent] = pose
                continue
            shape = (g["type"], tuple(np.round(g["size"], 6)), tuple(np.round(g["rgba"], 4)))
            if self._shape_keys.get(ent) != shape:
                rec.log(ent, _shape(g))
                self._shape_keys[ent] = shape
            if self._pose_keys.get(ent) != pose:
                rec.log(ent, rr.Transform3D(translation=g["pos"], quaternion=g["quat"]))
                self._pose_keys[ent] = pose
        for ent in [e for e in self._shape_keys if e.startswith(f"{p}/geoms/") and e not in seen]:
            rec.log(ent, rr.Clear(recursive=False))  # parked below the floor: gone from the scene
            del self._shape_keys[ent], self._pose_keys[ent]
        for cam, c in snapshot["cameras"].items():
            ent = f"{p}/cameras/{cam}"
            pose = _pose_key(c["pos"], c["quat"])
            if self._pose_keys.get(ent) != pose:
                rec.log(ent, rr.Transform3D(translation=c["pos"], quaternion=c["quat"]))
                self._pose_keys[ent] = pose

    def log_step(self, task_name: str, episode: int, step: Any, snapshot: Mapping[str, Any],
                 methods: Mapping[str, Mapping[str, Any]], kl: Mapping[str, Mapping[str, float]],
                 dialog: Mapping[str, Any] | None, *, session_time: float | None = None,
                 decision: Any = None) -> int:
        """Log one task step at the next global `step`; returns that step number.

        `step` is a `study.tasks.Step`, `snapshot` its :func:`study.tasks.snapshot.scene_snapshot`.
        ``methods[m]`` holds ``robot_belief``, ``human_belief`` (arrays over the task's classes)
        and ``human_views`` ([N,64,64,3] or None). ``kl[measure][m]`` is the method's KL at this
        step (missing entries are not logged). `dialog` (see :func:`dialog_entry`) is logged to
        ``/<task>/dialog`` when given. `session_time` (s) defaults to the recording's clock.
        `decision` (a :class:`study.session.query_policy.Decision`, the choice that led to this step) logs
        each candidate query's gain to ``/<task>/robot/query_gain`` and the choice to the dialogue.
        """
        if self._closed:
            raise RecordingError(f"{self.path}: recording is closed; open a new SessionRecording")
        rec, p, n = self.rec, f"/{task_name}", self.global_step
        t = self._clock() - self._t0 if session_time is None else float(session_time)
        rec.set_time(TIMELINE_STEP, sequence=n)
        rec.set_time(TIMELINE_TIME, duration=t)
        truth = step.truth
        if task_name not in self._task_static:
            self._log_task_static(task_name, truth.classes, snapshot)
        self._log_world(task_name, snapshot)
        for cam in CAMERA_NAMES if self.images else ():
            image = rr.Image(step.images[cam])
            rec.log(f"{p}/cameras/{cam}", image)
            rec.log(f"{p}/world/cameras/{cam}/image", image)
        if step.t == 0:
            rec.log(f"{p}/dialog", rr.TextLog(f"episode {episode} begins", level="DEBUG"))
        if decision is not None:
            self._log_decision(task_name, episode, step.t, decision)
        if dialog is not None:
            rt = dialog.get("response_time_s")
            rt_text = "" if rt is None else f" ({float(rt):.2f} s)"
            text = (f"ep {episode} t {step.t}: robot asks {dialog.get('query', step.query)!r}; "
                    f"human answers {dialog.get('answer', step.message)!r}{rt_text}")
            rec.log(f"{p}/dialog", rr.TextLog(text, level="INFO"))
        # The colour goes with every chart: BarChart.from_fields(color=...) alone fails in 0.41.
        for measure in MEASURES:
            values = np.asarray(getattr(truth, measure), np.float64)
            rec.log(f"{p}/truth/{measure}", rr.BarChart(values, color=TRUTH_COLOUR))
        for m, out in methods.items():
            colour = method_colour(m, self.methods.index(m) if m in self.methods else 0)
            for measure in MEASURES:
                rec.log(f"{p}/methods/{m}/{measure}", rr.BarChart(np.asarray(out[measure], np.float64), color=colour))
            views = out.get("human_views") if self.images else None
            if views is not None:
                rec.log(f"{p}/methods/{m}/human_view", rr.Image(mosaic(views, self.max_views)))
        for measure, per_method in kl.items():
            for m, value in per_method.items():
                rec.log(f"{p}/metrics/kl/{measure}/{m}", rr.Scalars(float(value)))
        self.global_step += 1
        return n

    def _log_decision(self, task_name: str, episode: int, t: int, decision: Any) -> None:
        """The gain of every candidate query as a bar chart, and the choice as a dialogue line."""
        p, rec = f"/{task_name}", self.rec
        queries = list(decision.gains)
        if task_name not in self._query_docs:
            rows = "\n".join(f"| {i} | {q} |" for i, q in enumerate(queries))
            rec.log(f"{p}/robot/queries", rr.TextDocument(f"| bar | query |\n| --- | --- |\n{rows}",
                                                          media_type="text/markdown"), static=True)
            self._query_docs.add(task_name)
        rec.log(f"{p}/robot/query_gain", rr.BarChart(np.asarray([decision.gains[q] for q in queries], np.float64),
                                                     color=names.rgb(names.ROBOT_ROWS)))
        weighed = ", ".join(f"{q} {decision.gains[q]:.2f}" for q in queries)
        choice = f"asks {decision.query!r}" if decision.query != "none" else "asks nothing"
        rec.log(f"{p}/dialog", rr.TextLog(
            f"ep {episode} t {t}: robot's expected gains (nats) {weighed}; cost {decision.cost:.2f}, "
            f"P(human sees) {decision.visibility:.2f} -> {choice}, action {decision.action}", level="DEBUG"))

    def flush(self) -> None:
        """Push everything logged so far into the file (it also flushes by itself every ~200 ms)."""
        self.rec.flush()

    def close(self) -> None:
        """Flush, write the footer and close the file; safe to call twice."""
        if not self._closed:
            try:
                # A viewer that went away must not hang the session: the file sink has the data.
                self.rec.flush(timeout_sec=STREAM_FLUSH_S if self.stream else 1e38)
            except Exception as err:  # rerun raises its own error type on a flush timeout
                print(f"{self.path}: the live viewer did not take all data ({err}); the file is complete",
                      file=sys.stderr)
            self.rec.disconnect()
            self._closed = True

    def __enter__(self) -> SessionRecording:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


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
    charts = [rrb.BarChartView(origin=f"{p}/truth/{measure}", name=f"truth · {measure}") for measure in MEASURES[:1]]
    charts += [rrb.BarChartView(origin=f"{p}/methods/{m}/{MEASURES[0]}", name=f"{m} · robot") for m in methods]
    charts += [rrb.BarChartView(origin=f"{p}/truth/{MEASURES[1]}", name="truth · human_belief")]
    charts += [rrb.BarChartView(origin=f"{p}/methods/{m}/{MEASURES[1]}", name=f"{m} · human") for m in methods]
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


# ---- the rerun CLI and reading back --------------------------------------------------------------
def rerun_executable() -> str:
    """The `rerun` CLI shipped with rerun-sdk in this environment (falls back to PATH)."""
    beside = Path(sys.executable).parent / "rerun"
    found = str(beside) if beside.exists() else shutil.which("rerun")
    if found is None:
        raise RecordingError("the rerun CLI is not installed; run `pip install rerun-sdk[catalog]==0.41.*`")
    return found


def _run_cli(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "RERUN_ANALYTICS": "0"}  # no telemetry from tests and sessions
    return subprocess.run([rerun_executable(), *args], capture_output=True, text=True, env=env, check=False)


def _last_line(text: str) -> str:
    lines = [ln.strip() for ln in text.strip().splitlines() if ln.strip()]
    return lines[-1] if lines else "no output"


def verify_recording(path: str | Path, *, check_footers: bool = True) -> None:
    """Run `rerun rrd verify` on `path`; raise :class:`RecordingError` if it fails."""
    path = Path(path)
    if not path.exists():
        raise RecordingError(f"{path}: no such recording")
    out = _run_cli("rrd", "verify", f"--check-footers={str(check_footers).lower()}", str(path))
    if out.returncode != 0:
        raise RecordingError(f"{path}: rerun rrd verify failed: {_last_line(out.stderr + out.stdout)}")


def repair_recording(path: str | Path) -> Path:
    """Rewrite a torn recording (a killed writer leaves no footer) with `rerun rrd optimize`.

    The repaired file replaces `path` atomically only once it verifies; returns `path`.
    """
    path = Path(path)
    if not path.exists():
        raise RecordingError(f"{path}: no such recording")
    tmp = path.with_name(path.name + ".repair.rrd")
    out = _run_cli("rrd", "optimize", str(path), "-o", str(tmp))
    if out.returncode != 0 or not tmp.exists():
        tmp.unlink(missing_ok=True)
        raise RecordingError(f"{path}: rerun rrd optimize could not repair it: {_last_line(out.stderr + out.stdout)}")
    try:
        verify_recording(tmp)
    except RecordingError:
        tmp.unlink(missing_ok=True)
        raise
    os.replace(tmp, path)
    return path


def _recording_chunks(path: str | Path) -> list:
    from rerun.chunk import RrdReader  # needs rerun-sdk[catalog]

    return RrdReader(str(path)).stream().to_chunks()


def read_entities(path: str | Path) -> dict[str, set[int]]:
    """Entity path -> the `step` values it has data at. Static-only entities map to an empty set."""
    found: dict[str, set[int]] = {}
    for chunk in _recording_chunks(path):
        steps = found.setdefault(chunk.entity_path, set())
        if not chunk.is_static and TIMELINE_STEP in chunk.timeline_names:
            steps.update(int(s) for s in chunk.to_record_batch().column(TIMELINE_STEP).to_pylist())
    return found


def read_rows(path: str | Path) -> dict[str, list[tuple]]:
    """Entity path -> its rows as sorted, comparable tuples (row ids left out, which are random).

    Chunk boundaries depend on when the batcher flushed, so rows are compared, not chunks.
    """
    return _rows_of(_recording_chunks(path))


def _rows_of(chunks: Sequence) -> dict[str, list[tuple]]:
    rows: dict[str, list[tuple]] = {}
    for chunk in chunks:
        batch = chunk.to_record_batch()
        columns = [n for n in batch.schema.names if "RowId" not in n]
        for row in batch.select(columns).to_pylist():
            rows.setdefault(chunk.entity_path, []).append(tuple(sorted((k, repr(v)) for k, v in row.items() if v is not None)))
    return {k: sorted(v) for k, v in rows.items()}


def read_properties(path: str | Path) -> dict[str, dict[str, Any]]:
    """The recording properties of an .rrd: property name -> {field: value} (``recording`` holds
    the recording name)."""
    props: dict[str, dict[str, Any]] = {}
    for chunk in _recording_chunks(path):
        if not chunk.entity_path.startswith("/__properties"):
            continue
        name = chunk.entity_path.removeprefix("/__properties").strip("/") or "recording"
        for row in chunk.to_record_batch().to_pylist():
            for k, v in row.items():
                if "RowId" in k or v is None:
                    continue
                value = v[0] if isinstance(v, list) and len(v) == 1 else v
                props.setdefault(name, {})[k.removeprefix(f"{name}.")] = value
    return props


# ---- the real viewer, headless ------------------------------------------------------------------
def viewer_check(path: str | Path, *, screenshot_dir: str | Path | None = None, port: int = 9877,
                 settle_s: float = 3.0) -> dict[str, list[str]]:
    """Open `path` in a headless native viewer and return, for every view of every task tab,
    view name -> the warnings/errors it reported (an empty list: it drew without complaint).

    A viewer only evaluates the views it shows, so each task's tab is shown in turn (as a
    blueprint file of that tab alone) at the task's last step. With `screenshot_dir`, saves
    ``<task>.png`` of each. Needs a Vulkan adapter (Debian: `mesa-vulkan-drivers`); raises
    RuntimeError when the viewer cannot start.
    """
    import tempfile

    from rerun.experimental import ViewerClient  # experimental in 0.41

    os.environ.setdefault("WGPU_BACKEND", "vulkan")
    path = Path(path).resolve()
    entities = read_entities(path)
    props = read_properties(path).get("session", {})
    methods, tasks = list(props.get("methods", [])), list(props.get("tasks", []))
    reports: dict[str, list[str]] = {}
    client = ViewerClient.spawn(headless=True, port=port, hide_welcome_screen=True,
                                executable_path=rerun_executable())
    try:
        store = client.open(str(path)).store_ids[0]
        location = next(r.location for r in client.get_state().recordings if r.store_id == store)
        with tempfile.TemporaryDirectory() as tmp:
            for task in tasks:
                steps = set().union(*(s for e, s in entities.items() if e.startswith(f"/{task}/")))
                if not steps:
                    continue
                rbl = Path(tmp) / f"{task}.rbl"
                _blueprint(methods, [task]).save(APPLICATION_ID, rbl)
                client.open(str(rbl), navigate=False)  # becomes the app's active blueprint
                client.set_location(location)
                client.set_time(TIMELINE_STEP, sequence=max(steps), play_state="paused", recording=store)
                time.sleep(settle_s)  # let the viewer paint a few frames so views report
                if screenshot_dir is not None:
                    Path(screenshot_dir).mkdir(parents=True, exist_ok=True)
                    (Path(screenshot_dir) / f"{task}.png").write_bytes(client.take_screenshot())
                for view in client.get_state().views:
                    if view.origin.startswith(f"/{task}/"):
                        reports[f"{view.name} ({view.origin})"] = [str(r) for r in view.reports]
    finally:
        client.quit()
    return reports


# ---- live viewing ---------------------------------------------------------------------------------
def grpc_url(value: str) -> str:
    """A viewer address as the SDK wants it: a port (``9876``), ``host:port`` or a full
    ``rerun+http://host:port/proxy`` URL; :class:`RecordingError` naming the fix otherwise."""
    from urllib.parse import urlsplit

    text = str(value).strip()
    if text.isdigit():
        text = f"rerun+http://{LOOPBACK}:{text}/proxy"
    elif "://" not in text:
        text = f"rerun+http://{text}/proxy"
    parts = urlsplit(text)
    try:
        port = parts.port
    except ValueError:
        port = None
    if parts.scheme not in ("rerun", "rerun+http", "rerun+https") or not parts.hostname or port is None or parts.path != "/proxy":
        raise RecordingError(f"--connect {value!r} is not a viewer address; give a port or a URL like "
                             f"rerun+http://{LOOPBACK}:9876/proxy")
    return text


def viewer_listening(url: str, timeout_s: float = 1.0) -> bool:
    """Whether something accepts connections at the host and port of `url`."""
    import socket
    from urllib.parse import urlsplit

    parts = urlsplit(url)
    try:
        with socket.create_connection((parts.hostname, parts.port), timeout=timeout_s):
            return True
    except OSError:
        return False


def free_port() -> int:
    """A TCP port on the loopback interface that nothing listens on right now."""
    import socket

    with socket.socket() as s:
        s.bind((LOOPBACK, 0))
        return int(s.getsockname()[1])


def viewer_command(port: int, *, headless: bool = False, save: str | Path | None = None) -> list[str]:
    """The rerun command of a viewer (or, with `save`, a window-less server that writes what it
    receives to that file) listening on 127.0.0.1:`port`."""
    cmd = [rerun_executable(), "--bind", LOOPBACK, "--port", str(port)]
    if save is not None:
        return [*cmd, "--save", str(save)]
    cmd += ["--expect-data-soon", "--hide-welcome-screen"]
    return [*cmd, "--headless"] if headless else cmd


def spawn_viewer(port: int | None = None, *, headless: bool = False, save: str | Path | None = None,
                 wait_s: float = 30.0) -> tuple[str, subprocess.Popen]:
    """Start a Rerun viewer on 127.0.0.1 (its own process group, outliving this one) and wait
    until it accepts connections; returns (its gRPC URL, the process)."""
    port = port or free_port()
    url = f"rerun+http://{LOOPBACK}:{port}/proxy"
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    proc = subprocess.Popen(viewer_command(port, headless=headless, save=save), env=env, stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            err = _last_line(proc.stderr.read().decode(errors="replace")) if proc.stderr else ""
            raise RecordingError(f"the Rerun viewer did not start (exit code {proc.returncode}: {err}); without a display "
                                 "run without --viewer and open the recordings later with `leapt-study view DIR`")
        if viewer_listening(url, 0.2):
            return url, proc
        time.sleep(0.1)
    proc.terminate()
    raise RecordingError(f"the Rerun viewer did not listen on {LOOPBACK}:{port} within {wait_s:.0f} s; "
                         "open the recordings later with `leapt-study view DIR`")


def write_blueprint(path: str | Path, methods: Sequence[str], tasks: Sequence[str]) -> Path:
    """Save the default blueprint of a study as an `.rbl` file the viewer opens with the recordings."""
    path = Path(path)
    _blueprint(list(methods), list(tasks)).save(APPLICATION_ID, path)
    return path


def read_stores(path: str | Path) -> dict[str, dict[str, list[tuple]]]:
    """Recording id -> entity path -> rows (as :func:`read_rows`), for a file holding several
    recordings (e.g. what a viewer or server received from a whole session)."""
    reader = _reader(path)
    return {store.recording_id: _rows_of(reader.stream(store=store).to_chunks()) for store in reader.recordings()}


def blueprint_count(path: str | Path) -> int:
    """How many blueprint stores an `.rrd`/`.rbl` file holds."""
    return len(_reader(path).blueprints())


def _reader(path: str | Path):
    """An `RrdReader`; a file without footer (what a `--save` server writes) is read whole, quietly."""
    import warnings

    from rerun.chunk import RrdReader

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="RRD file has no footer")
        return RrdReader(str(path))
