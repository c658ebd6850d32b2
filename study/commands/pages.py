"""`leapt-study pages`: write docs/RESULTS.md and docs/RESULTS_ACTIVE.md from the results files."""

from __future__ import annotations

import argparse
from pathlib import Path

from study.outputs import atomic_write


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `pages` sub-command."""
    p = subparsers.add_parser(
        "pages", help="write the results pages (docs/RESULTS*.md) from the results folders",
        description="Write docs/RESULTS.md from results/evaluate/ and results/evaluate_seeds/, and "
        "docs/RESULTS_ACTIVE.md from results/active/: every table and figure on them comes from "
        "those files. --check only says which pages differ (exit 1 if any).")
    p.add_argument("--root", default=".", help="the repository root (default: the current folder)")
    p.add_argument("--check", action="store_true", help="write nothing; exit 1 if a page is not current")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from study.pages import render_pages

    root = Path(args.root)
    stale = []
    for page, text in render_pages(root).items():
        path = root / page
        current = path.is_file() and path.read_text(encoding="utf-8") == text
        if not current:
            stale.append(page)
            if not args.check:
                atomic_write(path, text)
        print(f"{page}: {'current' if current else 'differs from the results' if args.check else 'written'}")
    return 1 if args.check and stale else 0
