"""`leapt-study view DIR`: open a study's recordings in the Rerun viewer with the default blueprint.

With a display, the native viewer; without one (no DISPLAY or WAYLAND_DISPLAY, e.g. over SSH or
in a container), Rerun's web viewer served on 127.0.0.1, its address printed to open in a browser.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
from pathlib import Path

from study.errors import UserError

BLUEPRINT_FILE = "blueprint.rbl"


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `view` sub-command."""
    p = sub.add_parser("view", help="open a study's recordings in the Rerun viewer (default blueprint)",
                       description="Open every participant's .rrd of a recordings folder in the native Rerun "
                       "viewer (bound to 127.0.0.1), laid out with the study's default blueprint "
                       "(written to DIR/blueprint.rbl). Without a display (DISPLAY and WAYLAND_DISPLAY unset) "
                       "Rerun's web viewer is served on 127.0.0.1 instead and its address printed.")
    p.add_argument("folder", metavar="DIR", help="a recordings folder, e.g. recordings/pilot")
    p.add_argument("--print", dest="print_only", action="store_true",
                   help="write the blueprint and print the viewer command instead of starting it")
    p.add_argument("--web", action="store_true", help="serve the web viewer even where there is a display")
    p.add_argument("--port", type=int, default=None, help="the web viewer's gRPC port (default: a free one)")
    p.add_argument("--web-port", type=int, default=None, help="the web viewer's HTTP port (default: a free one)")
    p.set_defaults(func=run)


def study_layout(folder: Path, recordings: list[Path]) -> tuple[list[str], list[str]]:
    """The methods and tasks of the study in `folder`: from session.json, else from a recording."""
    manifest = folder / "session.json"
    if manifest.is_file():
        try:
            m = json.loads(manifest.read_text(encoding="utf-8"))
            return list(m["methods"]), list(m["tasks"])
        except (json.JSONDecodeError, KeyError, TypeError):
            raise UserError(f"{manifest}: not a session manifest (fields `methods` and `tasks`); "
                            "re-run the study or delete the file") from None
    from study.recording.verify import read_properties

    props = read_properties(recordings[0]).get("session", {})
    methods, tasks = props.get("methods"), props.get("tasks")
    if not methods or not tasks:
        raise UserError(f"{recordings[0]}: has no session properties (methods, tasks); open it with `rerun` directly")
    return list(methods), list(tasks) if isinstance(tasks, list) else [tasks]


def run(args: argparse.Namespace) -> int:
    """Write the blueprint and start (or print) the viewer: `rerun --bind 127.0.0.1 DIR/*.rrd
    DIR/blueprint.rbl`, or without a display the web viewer (:func:`serve_web`)."""
    from study.recording.blueprint import write_blueprint
    from study.recording.verify import rerun_executable
    from study.recording.viewer import LOOPBACK, has_display

    folder = Path(args.folder)
    if not folder.is_dir():
        raise UserError(f"{folder}: no such recordings folder; give the --out folder of `leapt-study run`, e.g. recordings/pilot")
    recordings = sorted(folder.glob("*.rrd"))
    if not recordings:
        raise UserError(f"{folder}: holds no .rrd recordings; run a study into it first (`leapt-study run PROTOCOL --out {folder}`)")
    methods, tasks = study_layout(folder, recordings)
    files = [*recordings, write_blueprint(folder / BLUEPRINT_FILE, methods, tasks)]
    if args.web or not has_display():
        return serve_web(files, args)
    cmd = [rerun_executable(), "--bind", LOOPBACK, *map(str, files)]
    print(shlex.join(cmd))
    if args.print_only:
        return 0
    return subprocess.run(cmd, env={**os.environ, "RERUN_ANALYTICS": "0"}, check=False).returncode


def serve_web(files: list[Path], args: argparse.Namespace) -> int:
    """Serve Rerun's web viewer with `files` on 127.0.0.1, print its address, run until Ctrl-C."""
    from study.recording.viewer import (
        free_port,
        has_display,
        serve_web_viewer,
        stop_viewer,
        web_viewer_command,
        web_viewer_url,
    )

    grpc_port, web_port = args.port or free_port(), args.web_port or free_port()
    why = "" if has_display() else "no display here (DISPLAY and WAYLAND_DISPLAY are unset): "
    if args.print_only:
        print(shlex.join(web_viewer_command(grpc_port, web_port, files)))
        print(f"then open {web_viewer_url(grpc_port, web_port)}")
        return 0
    url, _grpc, proc = serve_web_viewer(files, grpc_port=grpc_port, web_port=web_port)
    print(f"{why}Rerun's web viewer serves {len(files) - 1} recording(s) of {files[0].parent}; open in a browser "
          f"on this machine:\n  {url}\n(from another machine forward both ports first: "
          f"ssh -L {web_port}:127.0.0.1:{web_port} -L {grpc_port}:127.0.0.1:{grpc_port} HOST); Ctrl-C stops it",
          flush=True)
    try:
        return proc.wait()
    except KeyboardInterrupt:
        return 0
    finally:
        stop_viewer(proc)
