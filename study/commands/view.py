"""`leapt-study view DIR`: open a study's recordings in the Rerun viewer with the default blueprint."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
from pathlib import Path

from study.errors import UserError

BLUEPRINT_FILE = "blueprint.rbl"


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `view` sub-command."""
    p = sub.add_parser("view", help="open a study's recordings in the Rerun viewer (default blueprint)",
                       description="Open every participant's .rrd of a recordings folder in the native Rerun "
                       "viewer (bound to 127.0.0.1), laid out with the study's default blueprint "
                       "(written to DIR/blueprint.rbl).")
    p.add_argument("folder", metavar="DIR", help="a recordings folder, e.g. recordings/pilot")
    p.add_argument("--print", dest="print_only", action="store_true",
                   help="write the blueprint and print the viewer command instead of starting it")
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
    """Write the blueprint and start (or print) `rerun --bind 127.0.0.1 DIR/*.rrd DIR/blueprint.rbl`."""
    from study.recording.blueprint import write_blueprint
    from study.recording.verify import rerun_executable
    from study.recording.viewer import LOOPBACK

    folder = Path(args.folder)
    if not folder.is_dir():
        raise UserError(f"{folder}: no such recordings folder; give the --out folder of `leapt-study run`, e.g. recordings/pilot")
    recordings = sorted(folder.glob("*.rrd"))
    if not recordings:
        raise UserError(f"{folder}: holds no .rrd recordings; run a study into it first (`leapt-study run PROTOCOL --out {folder}`)")
    methods, tasks = study_layout(folder, recordings)
    rbl = write_blueprint(folder / BLUEPRINT_FILE, methods, tasks)
    cmd = [rerun_executable(), "--bind", LOOPBACK, *map(str, recordings), str(rbl)]
    print(" ".join(cmd))
    if args.print_only:
        return 0
    return subprocess.run(cmd, env={**os.environ, "RERUN_ANALYTICS": "0"}, check=False).returncode
