"""Sub-commands of `leapt-study`: each module defines `register(subparsers)`.

`register` adds one sub-parser and sets `func=<callable(args) -> int>` on it. A module imports
only the standard library and light project modules at its top (no torch, SciPy, pandas,
statsmodels, MuJoCo or Rerun: those go inside the functions that do the work), so that every
`--help` answers at once; `tests/test_cli.py` holds this.
"""

import argparse
from collections.abc import Callable, Sequence

#: The post-hoc p adjustments of `stats` and `report` (`study.analysis.posthoc.PADJUST_METHODS`,
#: which imports SciPy; a test holds the two equal).
PADJUST_CHOICES = ("bonf", "holm")


def print_help_action(parser: argparse.ArgumentParser) -> Callable[[argparse.Namespace], int]:
    """The `func` of a command group called without a sub-command: print its help, exit 2."""

    def run_help(args: argparse.Namespace) -> int:
        parser.print_help()
        return 2

    return run_help


def table_row(cells: Sequence[object], widths: Sequence[int], right: Sequence[int] = ()) -> str:
    """One line of a plain-text table: cell i padded to widths[i], right-aligned where i is in
    `right` (numbers), two spaces between columns, no trailing blanks."""
    parts = [f"{str(c):>{w}}" if i in right else f"{str(c):<{w}}" for i, (c, w) in enumerate(zip(cells, widths, strict=True))]
    return "  ".join(parts).rstrip()


def text_table(headers: Sequence[str], rows: Sequence[Sequence[object]], right: Sequence[int] = ()) -> str:
    """A plain-text table with a header line and aligned columns, sized to its cells."""
    widths = [max(len(str(r[i])) for r in [headers, *rows]) for i in range(len(headers))]
    return "\n".join(table_row(r, widths, right) for r in [headers, *rows])
