"""`leapt-study`: the command-line entry point. Sub-commands live in `study/commands/`."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

import study.commands as commands
from study.errors import UserError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="leapt-study",
        description="LEAPT perspective-taking study harness (MuJoCo tasks, world models, Rerun, stats).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"study.commands.{info.name}")
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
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
