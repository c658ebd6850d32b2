"""The Rerun recording of a session: layout at every step, verify, determinism, repair after SIGKILL."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from recording_env import METHODS, STEPS, TASKS, write_session

from study.recording.blueprint import default_blueprint
from study.recording.layout import BELIEFS
from study.recording.verify import (
    RecordingError,
    read_entities,
    read_properties,
    read_rows,
    repair_recording,
    verify_recording,
)
from study.recording.writer import mosaic
from study.tasks import make_task
from study.tasks.snapshot import scene_snapshot

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, list[int]]]:
    path = tmp_path_factory.mktemp("rec") / "test" / "P01.rrd"
    return path, write_session(path)


def per_step_entities(task: str) -> list[str]:
    p = f"/{task}"
    ents = [f"{p}/cameras/{c}" for c in ("robot", "human", "world")]  # each frame once (not also in the frustum)
    ents += [f"{p}/truth/{ms}" for ms in BELIEFS]
    for m in METHODS:
        ents += [f"{p}/methods/{m}/{ms}" for ms in BELIEFS] + [f"{p}/methods/{m}/human_view"]
        ents += [f"{p}/metrics/kl/{ms}/{m}" for ms in BELIEFS]
    return ents


def test_recording_verifies(session):
    path, _ = session
    verify_recording(path)  # raises on failure, footer checked


def test_every_entity_at_every_step(session):
    path, occupied = session
    found = read_entities(path)
    for task, steps in occupied.items():
        assert len(steps) == STEPS
        for ent in per_step_entities(task):
            assert ent in found, f"{ent} missing"
            assert found[ent] == set(steps), f"{ent}: steps {sorted(found[ent])}, expected {steps}"
        assert found[f"/{task}/dialog"] == set(steps)  # the transcript: at the episode's start and each query
        assert f"/{task}/truth/classes" in found
        for cam in ("robot", "human", "world"):
            assert f"/{task}/world/cameras/{cam}" in found  # pinhole (static) + transform
            assert f"/{task}/world/cameras/{cam}/image" not in found  # the frame is stored once
        geoms = [e for e in found if e.startswith(f"/{task}/world/geoms/")]
        assert f"/{task}/world/geoms/robot_head" in geoms and f"/{task}/world/geoms/human_torso" in geoms
        assert not any("floor" in g for g in geoms)
    # tasks do not share steps: one global counter
    assert set(occupied["fetch_tool"]).isdisjoint(occupied["table_assembly"])


def test_same_session_same_entity_data(session, tmp_path):
    path, _ = session
    again = tmp_path / "again.rrd"
    write_session(again)
    a, b = read_rows(path), read_rows(again)
    assert a.keys() == b.keys()
    for ent in a:
        assert a[ent] == b[ent], f"{ent} differs between two runs of the same session"
    other = tmp_path / "other.rrd"
    write_session(other, seed=1)
    assert read_rows(other) != a  # the comparison can tell sessions apart


def test_killed_writer_is_repaired(tmp_path):
    path = tmp_path / "killed.rrd"
    code = textwrap.dedent(f"""
        import sys; sys.path.insert(0, {str(REPO / 'tests')!r})
        from pathlib import Path
        from recording_env import write_session
        write_session(Path({str(path)!r}), forever=True)
    """)
    env = {**os.environ, "PYTHONPATH": str(REPO), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=REPO, env=env)
    try:
        ready = Path(str(path) + ".ready")
        deadline = time.monotonic() + 180  # generous: a loaded machine starts MuJoCo and Rerun slowly
        while not ready.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        assert ready.exists(), "writer never reached the file"
        time.sleep(0.3)  # let it be mid-write
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    with pytest.raises(RecordingError):
        verify_recording(path)  # no footer
    repair_recording(path)
    verify_recording(path)
    found = read_entities(path)
    assert found["/fetch_tool/truth/robot_belief"]  # data logged before the kill survived


def test_repair_missing_file_is_one_sentence(tmp_path):
    with pytest.raises(RecordingError, match="no such recording"):
        repair_recording(tmp_path / "none.rrd")


def test_mosaic_and_blueprint():
    views = np.arange(6 * 4 * 4 * 3, dtype=np.uint8).reshape(6, 4, 4, 3)
    m = mosaic(views, max_views=5)
    assert m.shape == (8, 16, 3)
    assert (m[4:8, 0:4] == views[4]).all() and (m[4:8, 4:] == 0).all()
    with pytest.raises(ValueError):
        mosaic(np.zeros((0, 4, 4, 3), np.uint8))
    with pytest.raises(ValueError):
        default_blueprint(METHODS, [])


def _views(container) -> list:
    """Every view of a blueprint container, depth first."""
    kids = getattr(container, "contents", None)
    if type(container).__name__ in ("Tabs", "Vertical", "Horizontal", "Grid"):
        return [v for k in kids for v in _views(k)]
    return [container]


def test_blueprint_shows_what_the_session_logs(session):
    """One tab per task; every view's origin is an entity the session wrote (or its parent), and
    every method has its robot-belief, human-belief and sampled-view panels."""
    path, _ = session
    found = read_entities(path)
    bp = default_blueprint(METHODS, TASKS)
    tabs = bp.root_container.contents
    assert [t.name for t in tabs] == list(TASKS)
    for task, tab in zip(TASKS, tabs, strict=True):
        views = _views(tab)
        for v in views:
            origin = str(v.origin)
            assert origin.startswith(f"/{task}/"), f"{v.name}: origin {origin} outside its task's tab"
            assert any(e == origin or e.startswith(origin + "/") for e in found), f"{v.name}: nothing logged at {origin}"
        origins = {str(v.origin) for v in views}
        for m in METHODS:
            assert {f"/{task}/methods/{m}/{ms}" for ms in BELIEFS} | {f"/{task}/methods/{m}/human_view"} <= origins


def test_snapshot_geometry():
    task = make_task("fetch_tool")
    task.reset(seed=0)
    snap = scene_snapshot(task)
    names = {g["name"] for g in snap["geoms"]}
    assert "floor" not in names and "robot_head" in names
    assert all(g["pos"][2] > -5 for g in snap["geoms"])
    for g in snap["geoms"]:
        assert np.isclose(np.linalg.norm(g["quat"]), 1.0)
    cam = snap["cameras"]["human"]
    assert cam["resolution"] == (64, 64) and 0 < cam["fovy"] < 180
    # A MuJoCo camera looks along -z of its frame: the human looks towards the screen (+y).
    assert (-cam["xmat"][:, 2])[1] > 0
    task.close()


def test_properties(session):
    path, _ = session
    props = read_properties(path)
    assert props["session"]["study"] == "test" and props["session"]["participant"] == "P01"
    assert props["session"]["protocol_checksum"] == "sha256:0"
    assert props["session"]["methods"] == list(METHODS)
    assert props["seeds"] == {"participant": 7, "fetch_tool": 0, "table_assembly": 1}
    assert "P01" in props["recording"]["RecordingInfo:name"]
