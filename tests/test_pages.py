"""The results pages are written from the results files (`leapt-study pages`): the committed pages
are exactly what the results give, and a changed result changes the page."""

import json
import shutil
from pathlib import Path

import pandas as pd
import pytest
from results_env import copy_active_slice

from study.pages import PAGES, render_pages, stale_pages

ROOT = Path(__file__).resolve().parents[1]
RESULTS_PAGE, ACTIVE_PAGE = "docs/RESULTS.md", "docs/RESULTS_ACTIVE.md"


@pytest.fixture(scope="module")
def pages() -> dict[str, str]:
    """Both pages rendered once from the repository's results."""
    return render_pages(ROOT)


def test_committed_pages_are_what_the_results_give(pages):
    for page, text in pages.items():
        committed = (ROOT / page).read_text(encoding="utf-8")
        assert committed == text, f"{page} differs from the results: run `leapt-study pages` and commit it"


def test_results_page_reads_as_the_current_state(pages):
    text = pages[RESULTS_PAGE]
    assert len(text.splitlines()) <= 250
    for heading in ("## How to reproduce", "## Targets", "## Mean KL over steps and episodes",
                    "## Does it reproduce the paper?", "## What is missed"):
        assert heading in text
    assert "nan" not in text.lower().replace("nans", "")
    assert "What changed" not in text  # the rounds live in docs/journal/


def _copy_results(tmp: Path) -> Path:
    """A repository root holding the committed evaluations and results page, and a slice of the
    active study with the active page it gives (written here, so that the copy is current; the
    page of the whole active study is test_committed_pages_are_what_the_results_give's)."""
    for sub in ("results/evaluate", "results/evaluate_seeds"):
        shutil.copytree(ROOT / sub, tmp / sub, ignore=shutil.ignore_patterns("*.png"))
    (tmp / "docs").mkdir()
    shutil.copy(ROOT / RESULTS_PAGE, tmp / RESULTS_PAGE)
    copy_active_slice(tmp / "results" / "active")
    (tmp / ACTIVE_PAGE).write_text(PAGES[ACTIVE_PAGE](tmp), encoding="utf-8")
    return tmp


def test_a_changed_result_changes_the_page(tmp_path):
    root = _copy_results(tmp_path)
    assert stale_pages(root) == []
    csv = root / "results/evaluate/results.csv"
    df = pd.read_csv(csv)
    hit = (df.task == "table_assembly") & (df.method == "leapt_gru") & (df.measure == "belief_pt_kl")
    df.loc[hit, "value"] += 0.5
    df.to_csv(csv, index=False)
    assert stale_pages(root) == [RESULTS_PAGE]
    new = PAGES[RESULTS_PAGE](root)
    old = (ROOT / RESULTS_PAGE).read_text(encoding="utf-8")
    gap_line = next(ln for ln in new.splitlines() if ln.startswith("| belief-PT gap, LEAPT-GRU") and "seed 0" not in ln
                    and ln in new.split("### Table-Assembly")[1])
    assert gap_line not in old


def test_an_unbalanced_evaluation_is_left_out_and_named(tmp_path):
    root = _copy_results(tmp_path)
    meta_path = root / "results/evaluate_seeds/fetch_tool_s1/meta.json"
    meta = json.loads(meta_path.read_text())
    del meta["plan"]
    meta_path.write_text(json.dumps(meta))
    text = PAGES[RESULTS_PAGE](root)
    assert "Left out (their test plans are not balanced): `results/evaluate_seeds/fetch_tool_s1 (fetch_tool)`" in text
    assert "| Fetch-Tool | seed 1 |" not in text
