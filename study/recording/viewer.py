"""The Rerun viewer: start one (live, headless or as a saving server), find it, and check that a
recording draws in it without complaint.

Every viewer and server this project starts binds to the loopback interface only.
"""

from __future__ import annotations

import copy
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from study.recording.layout import TIMELINE_STEP
from study.recording.verify import (
    RecordingError,
    _last_line,
    read_entities,
    read_properties,
    rerun_executable,
)

if TYPE_CHECKING:  # experimental in rerun 0.41, imported where a viewer is driven
    from rerun.experimental import ViewerClient

LOOPBACK = "127.0.0.1"  # every viewer and server this project starts binds here only


# ---- the real viewer, headless ------------------------------------------------------------------
Blueprint = dict[str, dict]  # the viewer's blueprint JSON: entity path -> archetype -> fields
# A view draws something when more of its pixels than this change with its contents (measured on
# lavapipe: an empty view changes none, the sparsest one with data, a text view, 5 %).
CHANGED_SHARE = 0.002
CHANGED_LEVEL = 24  # a pixel has changed when a channel moved by more than this (of 255)


def viewer_check(path: str | Path, *, screenshot_dir: str | Path | None = None, port: int | None = None,
                 settle_s: float = 2.0) -> dict[str, list[str]]:
    """Open `path` in a headless native viewer on 127.0.0.1 and return, for every view of every
    task's tab, view name -> its problems (an empty list: displayed, drew something, no complaint).

    A problem is a warning/error the view reported, ``not displayed`` (the viewer did not paint it
    with its tab active) or ``empty`` (its pixels are those of the same view with its contents
    query emptied). Each task's tab of the recording's own blueprint is made the active tab in
    turn, at the task's last step. With `screenshot_dir`, saves ``<task>.png`` of each tab. Needs
    a Vulkan adapter (Debian: `mesa-vulkan-drivers`); RecordingError when the viewer cannot start.
    """
    from rerun.experimental import ViewerClient  # experimental in 0.41

    os.environ.setdefault("WGPU_BACKEND", "vulkan")
    path = Path(path).resolve()
    entities = read_entities(path)
    tasks = list(read_properties(path).get("session", {}).get("tasks", []))
    # ViewerClient.spawn takes no bind address and would listen on every interface: start our own
    # viewer, bound to loopback.
    url, proc = spawn_viewer(port, headless=True)
    reports: dict[str, list[str]] = {}
    try:
        client = ViewerClient.connect(url)
        store = _open_loaded(client, path)
        blueprint = client.get_blueprint(store_id=store).blueprint
        for task in tasks:
            steps = set().union(*(s for e, s in entities.items() if e.startswith(f"/{task}/")))
            if steps:
                reports.update(_check_tab(client, store, blueprint, task, max(steps), screenshot_dir, settle_s))
    finally:
        stop_viewer(proc)
    return reports


def _open_loaded(client: ViewerClient, path: Path, wait_s: float = 60.0) -> str:
    """Open `path` in the viewer, wait until it has finished loading, return its store id."""
    store = client.open(str(path)).store_ids[0]
    deadline = time.monotonic() + wait_s
    while client.get_state().loading and time.monotonic() < deadline:
        time.sleep(0.2)
    return store


def _check_tab(client: ViewerClient, store: str, blueprint: Blueprint, task: str, step: int,
               screenshot_dir: str | Path | None, settle_s: float) -> dict[str, list[str]]:
    """Show `task`'s tab at `step`, first with every view's contents emptied (the reference: what
    the view draws with nothing in it), then as recorded; view name -> its problems."""
    tab = _tab_of(blueprint, task)
    if tab is None:
        return {f"{task} tab": [f"the recording's blueprint has no tab named {task!r}"]}
    client.set_time(TIMELINE_STEP, sequence=step, play_state="paused", recording=store)
    shown = _with_active_tab(blueprint, *tab)
    ids = _views_under(blueprint, tab[1])
    client.set_blueprint(_emptied(shown, ids), store_id=store)
    time.sleep(settle_s)  # let the viewer paint a few frames
    reference = _views_pixels(client, ids)
    client.set_blueprint(shown, store_id=store)
    time.sleep(settle_s)
    if screenshot_dir is not None:  # before any view screenshot, which could raise a toast
        Path(screenshot_dir).mkdir(parents=True, exist_ok=True)
        (Path(screenshot_dir) / f"{task}.png").write_bytes(client.take_screenshot())
    drawn = _views_pixels(client, ids)
    if again := [v for v in ids if _unchanged(drawn[v], reference[v])]:
        time.sleep(settle_s)  # one more look before calling a view empty: its data may still be uploading
        drawn.update(_views_pixels(client, again))
    state = {view.view_id: view for view in client.get_state().views}
    reports = {}
    for v in ids:
        view = state[v]
        problems = [f"{r.severity}: {r.summary}" for r in view.reports]
        if drawn[v] is None or reference[v] is None:
            problems.append(f"not displayed: the viewer did not paint it with the {task} tab active")
        elif _unchanged(drawn[v], reference[v]):
            problems.append(f"empty: it draws nothing at step {step} (the same pixels as with its contents emptied)")
        reports[f"{view.name} ({view.origin})"] = problems
    return reports


def _tab_of(blueprint: Blueprint, task: str) -> tuple[str, str] | None:
    """(the Tabs container, the tab named `task` in it), as blueprint contents ids."""
    for key, entry in blueprint.items():
        box = entry.get("ContainerBlueprint", {})
        if box.get("container_kind") != "Tabs":
            continue
        for child in _contents(box):
            if blueprint.get(f"/{child}", {}).get("ContainerBlueprint", {}).get("display_name") == task:
                return key.removeprefix("/"), child
    return None


def _with_active_tab(blueprint: Blueprint, tabs: str, tab: str) -> Blueprint:
    """A copy of `blueprint` whose `tabs` container shows `tab`."""
    out = copy.deepcopy(blueprint)
    out[f"/{tabs}"]["ContainerBlueprint"]["active_tab"] = tab
    return out


def _views_under(blueprint: Blueprint, item: str) -> list[str]:
    """The view ids under the container `item` (``container/<id>``), in layout order."""
    if item.startswith("view/"):
        return [item.removeprefix("view/")]
    box = blueprint.get(f"/{item}", {}).get("ContainerBlueprint", {})
    return [v for child in _contents(box) for v in _views_under(blueprint, child)]


def _contents(box: dict) -> list[str]:
    """A container's children: the blueprint JSON gives a one-child container's as a bare string."""
    contents = box.get("contents", [])
    return [contents] if isinstance(contents, str) else list(contents)


def _emptied(blueprint: Blueprint, views: list[str]) -> Blueprint:
    """A copy of `blueprint` in which `views` show nothing (an empty contents query)."""
    out = copy.deepcopy(blueprint)
    for v in views:
        out[f"/view/{v}/ViewContents"] = {"ViewContents": {"query": ""}}
    return out


def _views_pixels(client: ViewerClient, view_ids: list[str]) -> dict[str, np.ndarray | None]:
    """Each view's pixels (see `_view_pixels`), asked for all at once: the viewer answers every
    pending screenshot from the next frame it paints (a frame is ~1 s on lavapipe)."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max(1, len(view_ids))) as pool:
        return dict(zip(view_ids, pool.map(lambda v: _view_pixels(client, v), view_ids), strict=True))


def _view_pixels(client: ViewerClient, view_id: str) -> np.ndarray | None:
    """The view's rectangle as the viewer painted it (BGR), None when it is not on screen."""
    import cv2

    try:
        png = client.take_screenshot(view_id)
    except ConnectionError as err:  # the bindings raise every gRPC status as ConnectionError
        if "(NotFound)" in str(err):  # the viewer paints, and finds, only the views on screen
            return None
        raise
    return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)


def _unchanged(drawn: np.ndarray | None, reference: np.ndarray | None) -> bool:
    """Whether `drawn` shows no more than `reference`, the same view with nothing in it."""
    if drawn is None or reference is None or drawn.shape != reference.shape:
        return False
    changed = np.abs(drawn.astype(np.int16) - reference.astype(np.int16)).max(axis=-1) > CHANGED_LEVEL
    return float(changed.mean()) <= CHANGED_SHARE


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


def has_display() -> bool:
    """Whether a native viewer can open a window here: always on macOS and Windows, elsewhere
    when DISPLAY (X11) or WAYLAND_DISPLAY is set (without, the native viewer panics in winit)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def web_viewer_command(grpc_port: int, web_port: int, files: Sequence[str | Path] = ()) -> list[str]:
    """`rerun --serve-web`: Rerun's web viewer over HTTP on 127.0.0.1:`web_port` and a gRPC server
    on 127.0.0.1:`grpc_port` that holds `files` (recordings, blueprints) and takes live streams."""
    return [rerun_executable(), "--serve-web", "--bind", LOOPBACK, "--port", str(grpc_port),
            "--web-viewer-port", str(web_port), *map(str, files)]


def web_viewer_url(grpc_port: int, web_port: int) -> str:
    """The address to open in a browser: the web viewer, told where its gRPC server is."""
    from urllib.parse import quote

    return f"http://{LOOPBACK}:{web_port}/?url={quote(f'rerun+http://{LOOPBACK}:{grpc_port}/proxy', safe='')}"


def serve_web_viewer(files: Sequence[str | Path] = (), *, grpc_port: int | None = None, web_port: int | None = None,
                     wait_s: float = 30.0) -> tuple[str, str, subprocess.Popen]:
    """Serve Rerun's web viewer with `files` on 127.0.0.1 (its own process group) and wait until
    both its ports accept connections; returns (the browser URL, the gRPC URL, the process)."""
    grpc_port, web_port = grpc_port or free_port(), web_port or free_port()
    grpc = f"rerun+http://{LOOPBACK}:{grpc_port}/proxy"
    proc = _start(web_viewer_command(grpc_port, web_port, files), [grpc, f"http://{LOOPBACK}:{web_port}/"], wait_s)
    return web_viewer_url(grpc_port, web_port), grpc, proc


def spawn_viewer(port: int | None = None, *, headless: bool = False, save: str | Path | None = None,
                 wait_s: float = 30.0) -> tuple[str, subprocess.Popen]:
    """Start a Rerun viewer on 127.0.0.1 (its own process group, outliving this one) and wait
    until it accepts connections; returns (its gRPC URL, the process).

    Without a display (see :func:`has_display`) a windowed viewer cannot open: Rerun's web viewer
    is served instead (:func:`serve_web_viewer`), and the address to open in a browser printed."""
    if not headless and save is None and not has_display():
        url, grpc, proc = serve_web_viewer(grpc_port=port, wait_s=wait_s)
        print(f"no display here (DISPLAY and WAYLAND_DISPLAY are unset): open Rerun's web viewer at {url}", flush=True)
        return grpc, proc
    port = port or free_port()
    url = f"rerun+http://{LOOPBACK}:{port}/proxy"
    return url, _start(viewer_command(port, headless=headless, save=save), [url], wait_s)


def _start(cmd: list[str], urls: list[str], wait_s: float) -> subprocess.Popen:
    """Run a rerun command in its own process group until something listens at every one of `urls`."""
    import tempfile

    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    # its log goes to a file, not a pipe: a long-lived server would block once a pipe nobody reads is full
    with tempfile.TemporaryFile() as log:
        proc = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=log,
                                start_new_session=True)
        if _listens(proc, urls, wait_s):
            return proc
        log.seek(0)
        err = _last_line(re.sub(r"\x1b\[[0-9;]*m", "", log.read().decode(errors="replace")))
    if proc.poll() is not None:
        raise RecordingError(f"the Rerun viewer did not start (exit code {proc.returncode}: {err}); without a display "
                             "run without --viewer and open the recordings later with `leapt-study view DIR`")
    stop_viewer(proc, grace_s=0.0)
    raise RecordingError(f"the Rerun viewer did not listen at {', '.join(urls)} within {wait_s:.0f} s ({err}); "
                         "open the recordings later with `leapt-study view DIR`")


def _listens(proc: subprocess.Popen, urls: list[str], wait_s: float) -> bool:
    """Whether something listens at every one of `urls` within `wait_s`, while `proc` runs."""
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline and proc.poll() is None:
        if all(viewer_listening(u, 0.2) for u in urls):
            return True
        time.sleep(0.1)
    return False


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
