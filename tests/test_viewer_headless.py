"""The real Rerun viewer, headless: every view of every task's tab is displayed and draws something,
without complaint; a view left empty fails the check, by name; the viewer listens on loopback only.

Needs a Vulkan adapter; on Debian a software one (lavapipe) comes with
`apt-get install -y mesa-vulkan-drivers`. Skipped, with that command as the reason, only when no
Vulkan driver is installed (the viewer then panics "No graphics adapter was found").
"""

from __future__ import annotations

import glob
import os
import subprocess
from pathlib import Path

import psutil
import pytest
from recording_env import TASKS, write_session  # tests/ is on sys.path (no package)

from study.recording import viewer
from study.recording.verify import read_entities, rerun_executable
from study.recording.viewer import viewer_check

ICD_DIRS = ("/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d", "/usr/local/share/vulkan/icd.d")
# Table-Assembly entities the planted-defect recording leaves out, and the views they leave empty
PLANTED = {"/table_assembly/cameras/robot": "robot sees (/table_assembly/cameras/robot)",
           "/table_assembly/dialog": "dialogue (/table_assembly/dialog)"}


def _vulkan_driver_installed() -> bool:
    if os.environ.get("VK_ICD_FILENAMES") or os.environ.get("VK_DRIVER_FILES"):
        return True
    return any(glob.glob(f"{d}/*.json") for d in ICD_DIRS)


pytestmark = pytest.mark.skipif(not _vulkan_driver_installed(),
                                reason="no Vulkan driver for the headless Rerun viewer; "
                                       "apt-get install -y mesa-vulkan-drivers")


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("viewer") / "P01.rrd"
    write_session(path)
    return path


def _listening(pid: int) -> list[str]:
    """host:port of every TCP socket listening in the process `pid` and its children."""
    procs = [psutil.Process(pid), *psutil.Process(pid).children(recursive=True)]
    return [f"{c.laddr.ip}:{c.laddr.port}" for p in procs for c in p.net_connections(kind="inet")
            if c.status == psutil.CONN_LISTEN]


def test_every_view_displayed_and_drawn(session, tmp_path, monkeypatch):
    sockets: list[str] = []

    def spawn(*args, **kwargs):  # the check's own viewer: note where it listens
        url, proc = spawn_viewer(*args, **kwargs)
        sockets.extend(_listening(proc.pid))
        return url, proc

    spawn_viewer = viewer.spawn_viewer
    monkeypatch.setattr(viewer, "spawn_viewer", spawn)
    reports = viewer_check(session, screenshot_dir=tmp_path)
    assert sockets and all(s.startswith("127.0.0.1:") for s in sockets), sockets
    for task in TASKS:
        views = [v for v in reports if f"(/{task}/" in v]
        assert len(views) >= 20, f"{task}: only {len(views)} views came up: {views}"
        assert (tmp_path / f"{task}.png").stat().st_size > 10_000
    assert (tmp_path / "fetch_tool.png").read_bytes() != (tmp_path / "table_assembly.png").read_bytes()
    failed = {v: r for v, r in reports.items() if r}
    assert not failed, f"views with problems: {failed}"


def test_an_empty_view_fails_the_check(session, tmp_path):
    planted = tmp_path / "P01.rrd"
    # Fetch-Tool's entities go too: the check passes over a task with no data, and its views are
    # test_every_view_displayed_and_drawn's (half the viewer's work here)
    dropped = [*PLANTED, *(e for e in read_entities(session) if e.startswith("/fetch_tool/"))]
    drops = [arg for entity in dropped for arg in ("--drop-entity", entity)]
    subprocess.run([rerun_executable(), "rrd", "filter", str(session), "-o", str(planted), *drops],
                   check=True, capture_output=True, env={**os.environ, "RERUN_ANALYTICS": "0"})
    reports = viewer_check(planted)
    failed = {v: r for v, r in reports.items() if r}
    assert set(failed) == set(PLANTED.values()), failed
    for view in PLANTED.values():
        assert any(p.startswith("empty: ") for p in failed[view]), failed[view]
