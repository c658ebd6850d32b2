"""Viewing without a display: `leapt-study view DIR` (and `run --viewer`) serve Rerun's web viewer
on 127.0.0.1 and print its address instead of failing in the native viewer's window code; opened
in headless Chromium, the page shows the recording's views (each method's bars in its colour).

The browser test needs Debian's Chromium (`apt-get install -y chromium`) and playwright (the
`test` extra), which drives that browser: nothing is downloaded.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import psutil
import pytest
from recording_env import METHODS, TASKS, write_session

from study import names
from study.recording import viewer

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
LOADED_S = 300  # software WebGL on a loaded 2-core box: the page has shown the data within ~60 s
BAR_PIXELS = 2000  # pixels of each method's colour once its bars are drawn (the welcome page: < 200)


def _no_display(monkeypatch: pytest.MonkeyPatch) -> dict[str, str]:
    for name in ("DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(name, raising=False)
    return dict(os.environ)


def _listening(pid: int) -> list[str]:
    """host:port of every TCP socket listening in the process `pid` and its children."""
    procs = [psutil.Process(pid), *psutil.Process(pid).children(recursive=True)]
    return [f"{c.laddr.ip}:{c.laddr.port}" for p in procs for c in p.net_connections(kind="inet")
            if c.status == psutil.CONN_LISTEN]


def test_run_viewer_without_a_display_serves_the_web_viewer(monkeypatch, capsys):
    _no_display(monkeypatch)
    grpc, proc = viewer.spawn_viewer()
    try:
        assert grpc.startswith("rerun+http://127.0.0.1:") and viewer.viewer_listening(grpc)
        sockets = _listening(proc.pid)
        assert len(sockets) >= 2 and all(s.startswith("127.0.0.1:") for s in sockets), sockets
    finally:
        viewer.stop_viewer(proc)
    printed = capsys.readouterr().out
    assert "no display here" in printed and re.search(r"http://127\.0\.0\.1:\d+/\?url=rerun%2Bhttp", printed)


def _colour_counts(png: bytes) -> dict[str, int]:
    """Pixels of each method's colour as the web viewer paints its bars (80 % over the light or
    the dark theme's background)."""
    import cv2

    image = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1].astype(int)
    counts = {}
    for m in METHODS:
        rgb = np.array(names.METHOD_RGB[m])
        near = [np.abs(image - (0.8 * rgb + 0.2 * bg)).max(-1) <= 20 for bg in (255, 13)]
        counts[m] = int((near[0] | near[1]).sum())
    return counts


def _read_url(proc: subprocess.Popen, lines: list[str], wait_s: float) -> str:
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline and proc.poll() is None:
        for line in list(lines):
            if found := re.search(r"http://\S+", line):
                return found.group(0)
        time.sleep(0.2)
    raise AssertionError(f"`leapt-study view` printed no address: {''.join(lines)}")


def _page_colours(url: str, shot: Path) -> dict[str, int]:
    """Open `url` in headless Chromium; the method colours on the page once all are there (or at
    the deadline)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1600, "height": 900})
            page.goto(url)
            deadline, counts = time.monotonic() + LOADED_S, {}
            while time.monotonic() < deadline:
                time.sleep(5)
                png = page.screenshot(timeout=120_000)
                shot.write_bytes(png)
                counts = _colour_counts(png)
                if min(counts.values()) >= BAR_PIXELS:
                    break
            return counts
        finally:
            browser.close()


@pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="no Chromium for the web viewer test; apt-get install -y chromium")
def test_view_without_a_display_serves_the_recordings_to_a_browser(tmp_path, monkeypatch):
    pytest.importorskip("playwright.sync_api", reason="playwright is missing; pip install -e '.[test]'")
    folder = tmp_path / "study"
    folder.mkdir()
    write_session(folder / "P01.rrd")
    (folder / "session.json").write_text(json.dumps({"methods": list(METHODS), "tasks": list(TASKS)}))
    env = _no_display(monkeypatch)
    proc = subprocess.Popen([sys.executable, "-m", "study.cli", "view", str(folder)], cwd=ROOT, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True,
                            # a shell's background job ignores SIGINT and its children inherit that
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")), daemon=True).start()
    servers: list[psutil.Process] = []
    try:
        url = _read_url(proc, lines, 120)
        assert url.startswith("http://127.0.0.1:"), url
        servers = psutil.Process(proc.pid).children(recursive=True)
        sockets = _listening(proc.pid)
        assert len(sockets) >= 2 and all(s.startswith("127.0.0.1:") for s in sockets), sockets
        counts = _page_colours(url, tmp_path / "web_viewer.png")
        assert min(counts.values()) >= BAR_PIXELS, f"the page did not show every method's bars: {counts}"
    finally:
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C: the command stops its server and returns
        try:
            proc.wait(timeout=90)  # a loaded 2-core machine is slow to stop both servers
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 0, "".join(lines)
    assert not [s for s in servers if s.is_running() and s.status() != psutil.STATUS_ZOMBIE], "the server outlived `view`"
