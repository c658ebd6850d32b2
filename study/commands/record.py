"""`leapt-study record`: a person answers the robot live at the keyboard; every key is logged.

The key log (JSON lines, docs/KEYLOG.md) is written at --out, the results rows beside it
(same name, .csv) after each finished episode, and the human-seat view beside it (.png), rewritten
at each query so that an image viewer can show it. Replaying the key log gives the same results.
"""

from __future__ import annotations

import argparse
import hashlib
import signal
from pathlib import Path

from participants.keylog import UNBOUND, KeyLogHeader, KeyLogWriter
from study.errors import Stopped, UserError
from study.outputs import check_output_file
from study.registry import study_task_names
from study.session.protocol.checks import MAX_SEED, id_problem
from study.session.protocol.schema import MAX_EPISODES


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `record` sub-command."""
    p = subparsers.add_parser("record", help="answer the robot live at the keyboard; save a key log",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", required=True, help="the study task to run (fetch_tool, table_assembly, or any registered study task)")
    p.add_argument("--participant", required=True, help="participant id written into the log, e.g. P11")
    p.add_argument("--out", required=True, type=Path, help="key-log file to write (.jsonl)")
    p.add_argument("--episodes", type=int, default=4, help="episodes to run (default 4)")
    p.add_argument("--seed", type=int, default=0,
                   help="session seed; episode e uses task seed 1000*seed + e (default 0)")
    p.add_argument("--protocol", type=Path, default=None,
                   help="protocol file the log is bound to (its sha256 goes into the header); "
                        f"without it the log is '{UNBOUND}'")
    p.add_argument("--force", action="store_true",
                   help="overwrite an existing key log and its results and view files")
    p.set_defaults(func=run)


def protocol_checksum(path: Path | None) -> str:
    """sha256 of the protocol file, or "unbound" when none is given."""
    if path is None:
        return UNBOUND
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError as err:
        raise UserError(f"cannot read protocol {path} ({err.strerror}); pass an existing "
                        "--protocol file or leave it out") from err


def check_args(args: argparse.Namespace) -> tuple[Path, Path, Path]:
    """Refuse bad arguments before any work; returns the key log, results and view paths."""
    if args.task not in study_task_names():
        raise UserError(f"--task {args.task!r} cannot be recorded live; use one of {', '.join(study_task_names())}")
    if not 1 <= args.episodes <= MAX_EPISODES:
        raise UserError(f"--episodes must be within 1..{MAX_EPISODES}, got {args.episodes}")
    if not 0 <= args.seed <= MAX_SEED:
        raise UserError(f"--seed must be within 0..{MAX_SEED}, got {args.seed}")
    if (problem := id_problem(args.participant)) is not None:
        raise UserError(f"--participant {problem}")
    out: Path = args.out
    if out.suffix != ".jsonl":
        raise UserError(f"--out {out}: a key log is a .jsonl file (its results go beside it as .csv, "
                        f"its view as .png); pass e.g. --out {out.with_suffix('.jsonl').name}")
    csv_path, view_path = out.with_suffix(".csv"), out.with_suffix(".png")
    for path in (out, csv_path, view_path):
        check_output_file(path, "--out" if path == out else f"--out {out}: the file beside it,",
                          force=args.force, create_parent=True)
    return out, csv_path, view_path


def run(args: argparse.Namespace) -> int:
    """Run the live session; returns the exit code."""
    out, csv_path, view_path = check_args(args)
    from participants.keyboard import KeyboardParticipant
    from study.session.dialogue import run_dialogue_episode, session_episode_seed, write_rows
    from study.tasks import make_policy, make_task

    if args.force:
        csv_path.unlink(missing_ok=True)
    seeds = [session_episode_seed(args.seed, e) for e in range(args.episodes)]
    header = KeyLogHeader(task=args.task, participant=args.participant,
                          protocol_checksum=protocol_checksum(args.protocol),
                          seeds={"session": args.seed, "episodes": seeds})
    task = make_task(args.task)
    policy = make_policy(task)
    try:
        writer = KeyLogWriter(out, header, overwrite=args.force)
    except OSError as err:
        raise UserError(f"cannot write key log {out} ({err.strerror}); choose another --out") from err
    person = KeyboardParticipant(args.participant, keylog=writer, view_path=view_path)
    print(f"Recording {args.participant} on {args.task}: {args.episodes} episode(s).\n"
          f"Your view is shown in {view_path} (open it in an image viewer that reloads).\n"
          "Press the key of your answer. Ctrl-C or Ctrl-D stops; every answer given is kept.",
          flush=True)
    done = 0
    try:
        for episode, seed in enumerate(seeds):
            write_rows(csv_path, run_dialogue_episode(task, policy, person, episode, seed))
            done += 1
            print(f"-- episode {episode} done ({done}/{len(seeds)})", flush=True)
    except EOFError as err:
        finished = f"the {done} finished episode(s) in {csv_path}" if done else "no episode finished"
        raise UserError(f"{err}; the answers given are kept in {out}, {finished}") from err
    except KeyboardInterrupt as err:
        if isinstance(err, Stopped):
            raise
        finished = f"the {done} finished episode(s) in {csv_path}" if done else "no episode finished"
        raise Stopped(f"interrupted: every answer given is kept in {out}, {finished}; record again with "
                      "--force to start over", signal.SIGINT) from None
    finally:
        person.close()
        task.close()
    print(f"Saved key log {out} and results {csv_path}.", flush=True)
    return 0

