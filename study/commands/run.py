"""`leapt-study run`: run (or resume) a whole study from a protocol file."""

from __future__ import annotations

import argparse
import os
import signal
from pathlib import Path

DEFAULT_MODELS = "models/pilot"


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `run` sub-command."""
    p = sub.add_parser("run", help="run a study protocol: every participant, recordings, results, report",
                       description="Run every participant of a protocol on trained models (the shipped "
                       "models/pilot by default; nothing is trained), write one Rerun recording per participant, "
                       "the tidy results table and the report. Re-running resumes: finished participants are skipped.")
    p.add_argument("protocol", help="protocol TOML file, e.g. protocols/pilot.toml")
    p.add_argument("--out", default=None, help="recordings folder (default recordings/<study id>)")
    p.add_argument("--jobs", type=int, default=None,
                   help="participants run in parallel processes (default: 2 or the CPU count if smaller; "
                   "1 when a participant takes part in a browser, whose page only this process serves)")
    p.add_argument("--fresh", action="store_true", help="discard an earlier session in the folder and start over")
    p.add_argument("--no-report", action="store_true", help="do not write the report at the end")
    p.add_argument("--seed", type=int, default=None,
                   help="override the protocol's study.seed, which seeds the methods' sampling "
                   "(participants keep their own seeds; key logs are bound to theirs)")
    p.add_argument("--models", "--checkpoints", dest="models", default=DEFAULT_MODELS, metavar="DIR",
                   help=f"trained models: a shipped-format folder (default {DEFAULT_MODELS}) or a raw "
                   "`leapt-study train` folder such as checkpoints")
    p.add_argument("--executor", choices=("local", "ray"), default="local",
                   help="where participants run: local (a process pool of --jobs workers, the default) or "
                   "ray (one Ray task per participant; needs `pip install -e '.[cluster]'`, docs/SCALE.md)")
    p.add_argument("--address", default=None, metavar="ADDR",
                   help="with --executor ray: a Ray cluster on this machine's loopback, e.g. 127.0.0.1:6379 or auto "
                   "(default: start a local cluster of --jobs CPUs on 127.0.0.1 for this run)")
    live = p.add_mutually_exclusive_group()
    live.add_argument("--viewer", action="store_true",
                      help="spawn a Rerun viewer (on 127.0.0.1) and stream the session to it as it runs")
    live.add_argument("--connect", default=None, metavar="URL",
                      help="stream to a viewer that is already running: a port or rerun+http://127.0.0.1:9876/proxy")
    p.set_defaults(func=run)


#: What Ctrl-C says before the session touches its folder (imports, protocol, key logs, viewer).
NOTHING_WRITTEN = "stopped by SIGINT before the session started: nothing was written; run the same command again to start it"


def run(args: argparse.Namespace) -> int:
    """Run the study; print where the recordings and report are and how to open them.

    The protocol's path, TOML and schema are checked first, before any heavy import (torch,
    SciPy, Rerun, MuJoCo: seconds), then the rest of it with the task classes; only then are the
    session's libraries imported. Ctrl-C before the session starts says that nothing was
    written; once it has started, `study.session.folder.clean_stop` says what was kept."""
    from study.errors import Stopped, UserError
    from study.session.protocol.checks import MAX_SEED
    from study.session.protocol.schema import check_schema

    if args.jobs is not None and not 1 <= args.jobs <= 256:
        raise UserError(f"--jobs must be within 1..256, got {args.jobs}")
    if args.seed is not None and not 0 <= args.seed <= MAX_SEED:
        raise UserError(f"--seed must be within 0..{MAX_SEED}, got {args.seed}")
    if args.address is not None and args.executor != "ray":
        raise UserError(f"--address {args.address} needs --executor ray; add it or leave out --address")
    try:
        check_schema(args.protocol)
        out = _run(args)
    except KeyboardInterrupt as err:
        if isinstance(err, Stopped):
            raise
        raise Stopped(NOTHING_WRITTEN, signal.SIGINT) from None
    n = len(list(Path(out).glob("*.rrd")))
    print(f"recordings: {out}/ ({n} .rrd files, results.csv, session.json)")
    print(f"open them in the viewer: .venv/bin/leapt-study view {out}")
    return 0


def _run(args: argparse.Namespace) -> Path:
    """The rest of the protocol's check, the heavy imports and the session; returns its folder."""
    from study.errors import UserError
    from study.session.protocol.load import load_protocol

    protocol = load_protocol(args.protocol)  # the task-declared tables (imports MuJoCo)
    from study.recording.viewer import grpc_url, spawn_viewer, viewer_listening
    from study.session.runner import run_study

    if args.executor == "ray":
        from study.session.executors import require_ray

        require_ray()
    stream = None
    if args.connect is not None:
        stream = grpc_url(args.connect)
        if not viewer_listening(stream):
            raise UserError(f"--connect {args.connect}: no Rerun viewer listens at {stream}; start one with "
                            "`rerun --bind 127.0.0.1` or use --viewer")
    elif args.viewer:
        stream, _proc = spawn_viewer()  # its own process group: the window stays open after the run
        print(f"streaming live to the Rerun viewer at {stream}")
    web = any(spec.kind == "web" for spec in protocol.participants)
    jobs = args.jobs if args.jobs is not None else 1 if web else min(2, os.cpu_count() or 1)
    # the session prints `report: ...` itself when it writes one
    return run_study(protocol, args.out, jobs=jobs, fresh=args.fresh, report=not args.no_report,
                     seed=args.seed, checkpoints=args.models, stream=stream, executor=args.executor,
                     address=args.address)
