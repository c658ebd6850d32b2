"""`leapt-study record`: a person answers the robot live, at the keyboard or in a browser (--web);
every answer is logged.

The key log (JSON lines, docs/KEYLOG.md) is written at --out, the results rows beside it
(same name, .csv) after each finished episode. At the keyboard the human seat's view is written
beside it (.png, 384 x 384 with a caption), rewritten at each query so that an image viewer can
show it; with --web a page on 127.0.0.1 shows the view, the question and a button per answer
(docs/PARTICIPANTS.md), after a practice episode (episode -1 in the log and the rows). Replaying
the key log gives the same results. A session cut short goes on with --resume: the answers given
are replayed and the person takes over at the first unanswered step.
"""

from __future__ import annotations

import argparse
import hashlib
import signal
from pathlib import Path
from typing import Any

from participants.keylog import UNBOUND, KeyLogHeader
from participants.web import DEFAULT_PORT, LOOPBACK
from study.errors import Stopped, UserError
from study.outputs import check_output_file
from study.registry import study_task_names
from study.session.protocol.checks import MAX_SEED, id_problem
from study.session.protocol.schema import MAX_EPISODES


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `record` sub-command."""
    p = subparsers.add_parser("record", help="answer the robot live at the keyboard or in a browser; save a key log",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", required=True, help="the study task to run (fetch_tool, table_assembly, or any registered study task)")
    p.add_argument("--participant", required=True, help="participant id written into the log, e.g. P11")
    p.add_argument("--out", type=Path, default=None,
                   help="key-log file to write (.jsonl; default recordings/<participant>_<task>.jsonl)")
    p.add_argument("--episodes", type=int, default=4, help="episodes to run (default 4)")
    p.add_argument("--seed", type=int, default=0,
                   help="session seed; episode e uses task seed 1000*seed + e (default 0)")
    p.add_argument("--protocol", type=Path, default=None,
                   help="protocol file the log is bound to (its sha256 goes into the header); "
                        f"without it the log is '{UNBOUND}'")
    again = p.add_mutually_exclusive_group()
    again.add_argument("--force", action="store_true",
                       help="overwrite an existing key log and its results and view files")
    again.add_argument("--resume", action="store_true",
                       help="go on with an interrupted key log: its answers are replayed, the person "
                            "takes over at the first unanswered step (same --task, --participant, --seed, "
                            "--episodes, --protocol and device)")
    web = p.add_argument_group("in a browser")
    web.add_argument("--web", action="store_true", help="the person answers in a web page instead of the terminal")
    web.add_argument("--port", type=int, default=DEFAULT_PORT,
                     help=f"with --web: the page's port (default {DEFAULT_PORT}; 0: any free port)")
    web.add_argument("--host", default=LOOPBACK,
                     help=f"with --web: the interface to serve on (default {LOOPBACK}; any other needs the "
                          "token, generated and printed unless --token gives one; an SSH tunnel is safer)")
    web.add_argument("--token", default=None, help="with --web: the access token every request must carry")
    web.add_argument("--no-practice", action="store_true", help="with --web: no practice episode first")
    p.set_defaults(func=run, interrupted=interrupted)


def interrupted(args: argparse.Namespace) -> str:
    """What Ctrl-C says when it lands outside the session loop (e.g. while the task starts)."""
    return (f"interrupted: every answer given is kept in {args.out} (each is on disk when given); go on "
            "with the same command and --resume, or start over with --force")


def protocol_checksum(path: Path | None) -> str:
    """sha256 of the protocol file, or "unbound" when none is given."""
    if path is None:
        return UNBOUND
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError as err:
        raise UserError(f"cannot read protocol {path} ({err.strerror}); pass an existing "
                        "--protocol file or leave it out") from err


def _check_web_args(args: argparse.Namespace) -> None:
    if not args.web:
        for flag, given in (("--port", args.port != DEFAULT_PORT), ("--host", args.host != LOOPBACK),
                            ("--token", args.token is not None), ("--no-practice", args.no_practice)):
            if given:
                raise UserError(f"{flag} is for a session in a browser; add --web or leave out {flag}")
    if not 0 <= args.port <= 65535:
        raise UserError(f"--port must be within 0..65535, got {args.port}")
    if args.token is not None and not (8 <= len(args.token) <= 128 and args.token.replace("-", "").replace("_", "").isalnum()):
        raise UserError("--token must be 8-128 letters, digits, '-' or '_'; leave it out to have one generated")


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
    _check_web_args(args)
    if args.out is None:
        args.out = Path("recordings") / f"{args.participant}_{args.task}.jsonl"
    out: Path = args.out
    if out.suffix != ".jsonl":
        raise UserError(f"--out {out}: a key log is a .jsonl file (its results go beside it as .csv, "
                        f"its view as .png); pass e.g. --out {out.with_suffix('.jsonl').name}")
    if args.resume and not out.is_file():
        raise UserError(f"--out {out} does not exist, so there is nothing to resume; leave out --resume to start")
    if out.is_file() and not (args.force or args.resume):
        raise UserError(f"--out {out} exists: pass --resume to go on with that session (its answers are kept) "
                        "or --force to overwrite it, or choose another path")
    csv_path, view_path = out.with_suffix(".csv"), out.with_suffix(".png")
    for path in (out, csv_path, view_path):
        check_output_file(path, "--out" if path == out else f"--out {out}: the file beside it,",
                          force=args.force, ours=args.resume, create_parent=True)
    return out, csv_path, view_path


def run(args: argparse.Namespace) -> int:
    """Run the live session; returns the exit code."""
    out, csv_path, view_path = check_args(args)
    finished: list[int] = []
    try:
        _record(args, out, csv_path, view_path, finished)
    except EOFError as err:
        raise UserError(f"{err}; {_kept(args, out, csv_path, finished)}") from err
    except KeyboardInterrupt as err:
        if isinstance(err, Stopped):
            raise
        raise Stopped(f"interrupted: {_kept(args, out, csv_path, finished)}", signal.SIGINT) from None
    print(f"Saved key log {out} and results {csv_path}.", flush=True)
    return 0


def _kept(args: argparse.Namespace, out: Path, csv_path: Path, finished: list[int]) -> str:
    """What a stopped session kept and how to go on, as the end of one sentence."""
    done = (f"the {len(finished)} finished episode(s) in {csv_path}" if finished else "no episode finished")
    return (f"every answer given is kept in {out} and {done}; go on with the same command and --resume "
            "(the answers given are replayed), or start over with --force")


def _header(args: argparse.Namespace, seeds: list[int], practice: int | None) -> KeyLogHeader:
    all_seeds: dict[str, Any] = {"session": args.seed, "episodes": seeds}
    if practice is not None:
        all_seeds["practice"] = practice
    return KeyLogHeader(task=args.task, participant=args.participant, protocol_checksum=protocol_checksum(args.protocol),
                        seeds=all_seeds, device="web" if args.web else "keyboard")


def _record(args: argparse.Namespace, out: Path, csv_path: Path, view_path: Path, finished: list[int]) -> None:
    """The session: its task, the person (terminal or page), the episodes (practice first)."""
    from participants.keylog import KeyLogError, KeyLogWriter
    from study.session.dialogue import run_dialogue_episode, session_episode_seed, write_rows
    from study.tasks import make_policy, make_task
    from study.web.people import practice_seed
    from study.web.view import SeatView

    seeds = [session_episode_seed(args.seed, e) for e in range(args.episodes)]
    practice = practice_seed(args.seed) if args.web and not args.no_practice else None
    header = _header(args, seeds, practice)
    task = make_task(args.task)
    view, person = None, None
    try:
        policy, view = make_policy(task), SeatView(task)
        try:
            writer = KeyLogWriter(out, header, overwrite=args.force, resume=args.resume)
        except KeyLogError as err:
            raise UserError(f"{err} (--resume)") from None
        except OSError as err:
            raise UserError(f"cannot write key log {out} ({err.strerror}); choose another --out") from err
        if args.force or args.resume:
            csv_path.unlink(missing_ok=True)  # a resumed session's replayed answers write it again
        person = _web_person(args, task, writer, view, practice) if args.web else _terminal_person(args, writer, view, view_path)
        plan = ([(-1, practice)] if practice is not None else []) + list(enumerate(seeds))
        for episode, seed in plan:
            write_rows(csv_path, run_dialogue_episode(task, policy, person, episode, seed))
            if episode >= 0:
                finished.append(episode)
            what = "the practice episode" if episode < 0 else f"episode {episode} ({len(finished)}/{len(seeds)})"
            print(f"-- {what} done", flush=True)
    finally:
        if person is not None:
            person.close()
            page = getattr(person, "session", None)
            if page is not None:
                page.close()  # once the page has the debrief (or after a few seconds)
        if view is not None:
            view.close()
        task.close()


def _terminal_person(args: argparse.Namespace, writer: Any, view: Any, view_path: Path) -> Any:
    from participants.keyboard import KeyboardParticipant

    person = KeyboardParticipant(args.participant, keylog=writer, view_path=view_path, view=view.frame)
    resumed = writer.resumed.answers if writer.resumed is not None else []
    print(f"Recording {args.participant} on {args.task}: {args.episodes} episode(s)"
          + (f", going on after the {len(resumed)} answer(s) already given" if resumed else "") + ".\n"
          f"Your view is shown in {view_path} (open it in an image viewer that reloads).\n"
          "Press the key of your answer. Ctrl-C or Ctrl-D stops; every answer given is kept.", flush=True)
    return person


def _web_person(args: argparse.Namespace, task: Any, writer: Any, view: Any, practice: int | None) -> Any:
    from participants.web.participant import TaskPlan, WebParticipant, WebSession
    from participants.web.server import PortError
    from study.web.people import default_instructions

    try:
        page = WebSession(args.participant, host=args.host, port=args.port, token=args.token)
    except PortError as err:
        raise UserError(f"--port {args.port}: {err}") from None
    plan = TaskPlan(task.name, task.display_name, default_instructions(task), args.episodes, practice is not None)
    print(f"Recording {args.participant} on {args.task} in a browser: {args.episodes} episode(s)"
          + (" after a practice episode" if practice is not None else "") + ". Ctrl-C stops; every answer "
          "given is kept.", flush=True)
    return WebParticipant(page, plan, writer, view=view.png)
