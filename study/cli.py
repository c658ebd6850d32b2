"""`leapt-study`: the command-line entry point. Sub-commands live in `study/commands/`.

Every command module imports only the standard library and light project modules at its top;
torch, SciPy, pandas, statsmodels, MuJoCo and Rerun are imported inside the functions that do the
work, so `--help`, `--version`, `completion` and the refusal of bad input answer at once
(`bench/cli_startup.py`; `tests/test_cli.py` holds that no parser imports them).
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

import study
import study.commands as commands
from leapt.version import code_version
from study.errors import UserError

#: What Ctrl-C says before a command starts its work (while its parser is built and read).
STARTUP_INTERRUPT = "interrupted during start-up: nothing was written; run the same command again"
#: What Ctrl-C says during a command's work when the command itself says nothing more precise
#: (`run`, `train` and `record` do: what they kept and how to go on).
WORK_INTERRUPT = ("interrupted: the files it finished writing are kept whole (outputs are written "
                  "atomically); run the same command again")


def command_names() -> list[str]:
    """The sub-commands, one module each in `study/commands/`."""
    return sorted(m.name for m in pkgutil.iter_modules(commands.__path__))


def version() -> str:
    """`leapt-study VERSION (code version X)`: the package and the code it runs (with the git commit)."""
    return f"leapt-study {study.__version__} (code version {code_version()})"


class VersionAction(argparse.Action):
    """`--version`: the version line, computed only when asked for (it runs git)."""

    def __init__(self, option_strings: list[str], dest: str = argparse.SUPPRESS, help: str | None = None) -> None:
        super().__init__(option_strings, dest=dest, default=argparse.SUPPRESS, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        print(version())
        parser.exit()


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser of every sub-command, or of `only` (a command name) alone. No command module
    imports anything heavy at its top, so even the full parser is built in a fraction of a second."""
    parser = argparse.ArgumentParser(
        prog="leapt-study",
        description="LEAPT perspective-taking study harness (MuJoCo tasks, world models, Rerun, stats).",
    )
    parser.add_argument("--version", action=VersionAction, help="print the version and the code version, then exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in command_names():
        if only is None or name == only:
            importlib.import_module(f"study.commands.{name}").register(sub)
    return parser


def interrupted(args: argparse.Namespace, err: KeyboardInterrupt) -> str:
    """What a Ctrl-C kept and how to go on: the command's own sentence (a `study.errors.Stopped`
    carries it), else what the command registered (`interrupted`: a function of the arguments),
    else `WORK_INTERRUPT`."""
    if str(err):
        return str(err)
    hint = getattr(args, "interrupted", None)
    return hint(args) if callable(hint) else WORK_INTERRUPT


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    # the command is the first argument (the top level has only --help and --version); anything
    # else, e.g. a misspelt command, gets the full parser and its list of commands
    only = argv[0] if argv and argv[0] in command_names() else None
    try:
        parser = build_parser(only)
        args = parser.parse_args(argv)
    except KeyboardInterrupt:
        print(f"leapt-study{f' {only}' if only else ''}: {STARTUP_INTERRUPT}", file=sys.stderr)
        return 130
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except UserError as err:
        print(f"leapt-study {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as err:  # Ctrl-C; study.errors.Stopped carries its message and code
        print(f"leapt-study {args.command}: {interrupted(args, err)}", file=sys.stderr)
        return int(getattr(err, "exit_code", 130))


if __name__ == "__main__":
    sys.exit(main())
