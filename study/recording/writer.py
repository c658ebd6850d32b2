"""The Rerun writer of a study session: one `.rrd` per participant, logged step by step.

Only the modules of `study/recording/` import rerun (SPEC §2). :class:`SessionRecording` writes
the entity layout of `study.recording.layout` (SPEC §6, documented in docs/RECORDING.md) and
sends the default blueprint of `study.recording.blueprint` with the file.

`log_time` and `log_tick` are off and the recording id derives from study and participant, so
the same session gives the same entity data.
"""

from __future__ import annotations

import math
import sys
import time
import uuid
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import rerun as rr

from study import names
from study.errors import UserError
from study.recording.blueprint import _blueprint
from study.recording.content import (
    MAX_VIEWS,
    DialogEntry,
    DialogueDocument,
    classes_markdown,
    jpeg,
    mosaic,
    png,
)
from study.recording.layout import (
    APPLICATION_ID,
    BELIEFS,
    CAMERA_NAMES,
    TIMELINE_STEP,
    TIMELINE_TIME,
)
from study.recording.verify import RecordingError, compact_recording
from study.tasks.types import Step

if TYPE_CHECKING:  # type only: the recording sits below the session package (docs/ARCHITECTURE.md)
    from study.session.query_policy import Decision

__all__ = ["MAX_VIEWS", "SessionRecording", "dialog_entry", "method_colour", "mosaic", "recording_id"]

TRUTH_COLOUR = names.TRUTH_RGB
_POSE_DECIMALS = 6  # poses equal to 1 um / 1e-6 count as unchanged (no new transform logged)
STREAM_FLUSH_S = 30.0  # how long closing a streamed recording waits for the viewer


def method_colour(method: str, index: int = 0) -> tuple[int, int, int]:
    """The colour of `method` in every chart (a palette colour for methods not in the paper)."""
    return names.rgb(method, index)


def recording_id(study: str, participant: str) -> str:
    """A recording id fixed by study and participant (a fresh random id would change the file)."""
    return str(uuid.uuid5(uuid.NAMESPACE_URL, f"leapt-study/{study}/{participant}"))


def dialog_entry(query_text: str, answer_label: str, response_time_s: float | None) -> DialogEntry:
    """The `dialog` argument of :meth:`SessionRecording.log_step` (texts as the person saw them)."""
    return DialogEntry(query=query_text, answer=answer_label, response_time_s=response_time_s)


def _shape(geom: Mapping[str, Any]) -> rr.Boxes3D | rr.Ellipsoids3D | rr.Capsules3D | rr.Cylinders3D:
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
                 query_gains: bool = False, images: bool = True, compact: bool = True) -> None:
        """``images=False`` (protocol ``record = "beliefs"``) leaves out the camera images and the
        sampled human views: the dialogue, the 3D scene, the beliefs and the KL stay. `compact`:
        :meth:`close` merges the file's chunks (:func:`study.recording.verify.compact_recording`)."""
        missing = [k for k in ("study", "participant") if k not in properties]
        if missing:
            raise UserError(f"recording properties lack {missing}; pass study and participant")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.methods, self.tasks = list(methods), list(tasks)
        self.max_views, self.images, self.compact = max_views, images, compact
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
        self._last_step: dict[str, tuple[int, float]] = {}  # task -> (global step, session time) last logged
        self._dialogue: dict[str, DialogueDocument] = {}  # task -> the current episode's transcript
        self._shape_keys: dict[str, tuple] = {}  # entity -> shape last logged (dynamic geoms)
        self._pose_keys: dict[str, tuple] = {}  # entity -> pose last logged
        self._closed = False

    # ---- per task, once ---------------------------------------------------------------------
    def _log_task_static(self, task: str, classes: Sequence[str], snapshot: Mapping[str, Any]) -> None:
        p, rec = f"/{task}", self.rec
        rec.log(f"{p}/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log(f"{p}/truth/classes", rr.TextDocument(classes_markdown(classes), media_type="text/markdown"),
                static=True)
        colours = [method_colour(m, i) for i, m in enumerate(self.methods)]
        for m, colour in zip(self.methods, colours, strict=True):
            for measure in BELIEFS:
                rec.log(f"{p}/metrics/kl/{measure}/{m}", rr.SeriesLines(names=[names.display(m)], colors=[colour]),
                        static=True)
        # The KL plots' key (their own legends would cover the lines): one labelled dot per method.
        rec.log(f"{p}/metrics/key", rr.Points2D([[0.0, float(i)] for i in range(len(self.methods))],
                                                colors=colours, radii=0.12, show_labels=True,
                                                labels=[names.display(m) for m in self.methods]), static=True)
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

    def log_step(self, task_name: str, episode: int, step: Step, snapshot: Mapping[str, Any],
                 methods: Mapping[str, Mapping[str, np.ndarray | None]], kl: Mapping[str, Mapping[str, float]],
                 dialog: DialogEntry | None, *, session_time: float | None = None,
                 decision: Decision | None = None) -> int:
        """Log one task step at the next global `step`; returns that step number.

        `step` is a `study.tasks.Step`, `snapshot` its :func:`study.tasks.snapshot.scene_snapshot`.
        `episode` is the 0-based episode index of the results (shown from 1).
        ``methods[m]`` holds ``robot_belief``, ``human_belief`` (arrays over the task's classes)
        and ``human_views`` ([N,64,64,3] or None). ``kl[measure][m]`` is the method's KL at this
        step (missing entries are not logged). `dialog` (see :func:`dialog_entry`) is added to
        the episode's transcript at ``/<task>/dialog`` when given. `session_time` (s) defaults to
        the recording's clock. `decision` (a :class:`study.session.query_policy.Decision`, the
        choice that led to this step) logs each candidate query's gain to ``/<task>/robot/query_gain``
        and the choice to the transcript.
        """
        if self._closed:
            raise RecordingError(f"{self.path}: recording is closed; open a new SessionRecording")
        p, n = f"/{task_name}", self.global_step
        t = self._clock() - self._t0 if session_time is None else float(session_time)
        truth = step.truth
        if task_name not in self._task_static:
            self._log_task_static(task_name, truth.classes, snapshot)
        if step.t == 0 and task_name in self._last_step:
            self._break_lines(task_name)  # a new episode: its KL lines do not join the last one's
        self._set_time(n, t)
        self._log_world(task_name, snapshot)
        if self.images:
            self._log_images(task_name, step, methods)
        self._log_dialogue(task_name, episode, step.t, dialog, decision)
        # The colour goes with every chart: BarChart.from_fields(color=...) alone fails in 0.41.
        for measure in BELIEFS:
            self.rec.log(f"{p}/truth/{measure}", rr.BarChart(np.asarray(getattr(truth, measure), np.float64),
                                                             color=TRUTH_COLOUR))
        for m, out in methods.items():
            colour = method_colour(m, self.methods.index(m) if m in self.methods else 0)
            for measure in BELIEFS:
                self.rec.log(f"{p}/methods/{m}/{measure}", rr.BarChart(np.asarray(out[measure], np.float64),
                                                                      color=colour))
        for measure, per_method in kl.items():
            for m, value in per_method.items():
                self.rec.log(f"{p}/metrics/kl/{measure}/{m}", rr.Scalars(float(value)))
        self._last_step[task_name] = (n, t)
        self.global_step += 1
        return n

    def _set_time(self, step: int, session_time: float) -> None:
        self.rec.set_time(TIMELINE_STEP, sequence=step)
        self.rec.set_time(TIMELINE_TIME, duration=session_time)

    def _break_lines(self, task: str) -> None:
        """End the KL lines of `task`'s last episode: a Clear at its last step (a Clear at the new
        episode's first step would sort after that step's point and cut the line after it)."""
        self._set_time(*self._last_step[task])
        self.rec.log(f"/{task}/metrics/kl", rr.Clear(recursive=True))

    def _log_images(self, task: str, step: Step, methods: Mapping[str, Mapping[str, np.ndarray | None]]) -> None:
        """The task cameras (PNG, once each: the 3D view shows the same entity in its frustum) and
        each method's mosaic of sampled human views (JPEG)."""
        p = f"/{task}"
        for cam in CAMERA_NAMES:
            self.rec.log(f"{p}/cameras/{cam}", rr.EncodedImage(contents=png(step.images[cam]), media_type="image/png"))
        for m, out in methods.items():
            views = out.get("human_views")
            if views is not None:
                self.rec.log(f"{p}/methods/{m}/human_view",
                             rr.EncodedImage(contents=jpeg(mosaic(views, self.max_views)), media_type="image/jpeg"))

    def _log_dialogue(self, task: str, episode: int, t: int, dialog: DialogEntry | None,
                      decision: Decision | None) -> None:
        """The episode's transcript so far, whenever it changes (at the episode's start and at every
        exchange): question first, then the answer, never cut off (a text document wraps)."""
        doc = self._dialogue.setdefault(task, DialogueDocument())
        changed = t == 0
        if changed:
            doc.begin(episode)
        if decision is not None:
            self._log_gains(task, decision)
            doc.decision(t, decision)
            changed = True
        if dialog is not None:
            doc.exchange(t, dialog)
            changed = True
        if changed:
            self.rec.log(f"/{task}/dialog", rr.TextDocument(doc.markdown(), media_type="text/markdown"))

    def _log_gains(self, task_name: str, decision: Decision) -> None:
        """The gain of every candidate query as a bar chart (the queries' names beside it, once)."""
        p, rec = f"/{task_name}", self.rec
        queries = list(decision.gains)
        if task_name not in self._query_docs:
            rows = "\n".join(f"| {i} | {q} |" for i, q in enumerate(queries))
            rec.log(f"{p}/robot/queries", rr.TextDocument(f"| bar | query |\n| ---: | --- |\n{rows}",
                                                          media_type="text/markdown"), static=True)
            self._query_docs.add(task_name)
        rec.log(f"{p}/robot/query_gain", rr.BarChart(np.asarray([decision.gains[q] for q in queries], np.float64),
                                                     color=names.rgb(names.ROBOT_ROWS)))

    def flush(self) -> None:
        """Push everything logged so far into the file (it also flushes by itself every ~200 ms)."""
        self.rec.flush()

    def close(self) -> None:
        """Flush, write the footer, close the file and (with `compact`) merge its chunks; safe to
        call twice."""
        if not self._closed:
            try:
                # A viewer that went away must not hang the session: the file sink has the data.
                self.rec.flush(timeout_sec=STREAM_FLUSH_S if self.stream else 1e38)
            except Exception as err:  # rerun raises its own error type on a flush timeout
                print(f"{self.path}: the live viewer did not take all data ({err}); the file is complete",
                      file=sys.stderr)
            self.rec.disconnect()
            self._closed = True
            if self.compact:
                compact_recording(self.path)

    def __enter__(self) -> SessionRecording:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is not None:
            self.compact = False  # an error on the way out: close the file as it is, raise the error
        self.close()
