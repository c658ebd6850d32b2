"""`leapt-study`: the command-line entry point. Sub-commands live in `study/commands/`."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

import study.commands as commands
from study.errors import UserError


def command_names() -> list[str]:
    """The sub-commands, one module each in `study/commands/`."""
    return sorted(m.name for m in pkgutil.iter_modules(commands.__path__))


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser of every sub-command, or of `only` (a command name) alone.

    Importing every command module costs seconds (the report's statistics and plotting stack,
    `bench/cli_startup.py`), so `main` imports only the command it runs."""
    parser = argparse.ArgumentParser(
        prog="leapt-study",
        description="LEAPT perspective-taking study harness (MuJoCo tasks, world models, Rerun, stats).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in command_names():
        if only is None or name == only:
            importlib.import_module(f"study.commands.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    # the command is the first argument (the top level has only --help); anything else, e.g. a
    # misspelt command, gets the full parser and its list of commands
    only = argv[0] if argv and argv[0] in command_names() else None
    parser = build_parser(only)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except UserError as err:
        print(f"leapt-study {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as err:  # Ctrl-C; study.errors.Stopped carries its message and code
        print(f"leapt-study {args.command}: {err or 'interrupted'}", file=sys.stderr)
        return int(getattr(err, "exit_code", 130))


if __name__ == "__main__":
    sys.exit(main())
