"""The Rerun viewer: start one (live, headless or as a saving server), find it, and check that a
recording draws in it without complaint.

Every viewer and server this project starts binds to the loopback interface only.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

from study.recording.blueprint import _blueprint
from study.recording.layout import APPLICATION_ID, TIMELINE_STEP
from study.recording.verify import (
    RecordingError,
    _last_line,
    read_entities,
    read_properties,
    rerun_executable,
)

LOOPBACK = "127.0.0.1"  # every viewer and server this project starts binds here only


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
    stop_viewer(proc, grace_s=0.0)
    raise RecordingError(f"the Rerun viewer did not listen on {LOOPBACK}:{port} within {wait_s:.0f} s; "
                         "open the recordings later with `leapt-study view DIR`")


def _group_gone(proc: subprocess.Popen, wait_s: float) -> bool:
    """Whether every process of `proc`'s group has exited within `wait_s` (the launcher reaped)."""
    deadline = time.monotonic() + wait_s
    while True:
        proc.poll()  # reap the launcher, or the group never empties
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.05)


def stop_viewer(proc: subprocess.Popen, grace_s: float = 5.0) -> None:
    """Stop a viewer that `spawn_viewer` started, with everything in its process group.

    `rerun` is a Python launcher whose child is the viewer binary: a signal to the launcher alone
    leaves the binary running (and its port bound) after the launcher exits. Ctrl-C first (the
    binary closes a --save file cleanly), then SIGTERM, then SIGKILL, `grace_s` apart."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)  # start_new_session=True: the launcher leads its own group
        except ProcessLookupError:
            break
        if _group_gone(proc, grace_s):
            break
    proc.wait()
