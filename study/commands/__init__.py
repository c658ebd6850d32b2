"""Sub-commands of `leapt-study`: each module defines `register(subparsers)`.

`register` adds one sub-parser and sets `func=<callable(args) -> int>` on it.
"""

import argparse
from collections.abc import Callable


def print_help_action(parser: argparse.ArgumentParser) -> Callable[[argparse.Namespace], int]:
    """The `func` of a command group called without a sub-command: print its help, exit 2."""

    def run_help(args: argparse.Namespace) -> int:
        parser.print_help()
        return 2

    return run_help
