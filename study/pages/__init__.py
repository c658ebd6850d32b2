"""The results pages of `docs/`, written from the results files (`leapt-study pages`).

Every table and every figure of `docs/RESULTS.md` and `docs/RESULTS_ACTIVE.md` comes from the
results folders under `results/`; the prose around them carries no number the generator did not
insert. `tests/test_pages.py` regenerates both pages and fails on any difference.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from study.pages import active_page, results_page

#: page (relative to the repository root) -> the function that writes it from the root
PAGES: dict[str, Callable[[Path], str]] = {
    "docs/RESULTS.md": results_page.render,
    "docs/RESULTS_ACTIVE.md": active_page.render,
}


def render_pages(root: Path) -> dict[str, str]:
    """Every results page's text, from the results folders under `root`."""
    return {page: render(Path(root)) for page, render in PAGES.items()}


def stale_pages(root: Path) -> list[str]:
    """The pages whose committed text differs from what the results give (empty: all current)."""
    out = []
    for page, text in render_pages(root).items():
        path = Path(root) / page
        if not path.is_file() or path.read_text(encoding="utf-8") != text:
            out.append(page)
    return out
