"""Bounded statistics: a within factor of more than 50 levels (its k(k - 1)/2 post-hocs) is
refused in one sentence naming the column, its number of levels and --max-levels, before any
test runs; `--max-levels` allows more; a long analysis says how long it will take first. (The
refusal's time is bench/stats_levels.py's.)"""

from __future__ import annotations

from reliability_env import one_sentence
from stats_tables import analyze_tidy, refuses, scores, stats_args, tidy

from study.analysis import cost
from study.cli import main


def table(n: int, k: int, seed: int = 0):
    """n subjects x k conditions c000, c001, ... (more than the alphabet's letters)."""
    return tidy(scores(n, k, seed), [f"c{j:03d}" for j in range(k)])


def stats(path, *extra: str) -> int:
    return main(stats_args(path, *extra))


def test_300_levels_are_refused_in_one_sentence(tmp_path, capsys):
    path = tmp_path / "wide.csv"
    table(30, 300).to_csv(path, index=False)
    assert stats(path) == 2
    assert one_sentence(capsys.readouterr().err) == (
        f"leapt-study stats: error: column 'cond' (--within) in {path} has 300 levels, more than the 50 a "
        "within factor may have (44,850 pairwise comparisons, about 3 min); pass --max-levels 300 to allow "
        "them, or check that --within names the condition column.")


def test_max_levels_moves_the_bound(tmp_path, capsys):
    path = tmp_path / "four.csv"
    table(6, 4).to_csv(path, index=False)
    assert stats(path, "--max-levels", "3") == 2
    assert "has 4 levels, more than the 3 a within factor may have" in capsys.readouterr().err
    assert stats(path, "--max-levels", "4", "--json") == 0
    assert stats(path, "--max-levels", "1") == 2
    assert "--max-levels must be at least 2" in capsys.readouterr().err


def test_the_report_gets_the_same_bound():
    refuses(table(3, 51), "has 51 levels, more than the 50")


def test_a_long_analysis_says_its_cost_first(monkeypatch, capsys):
    monkeypatch.setattr(cost, "NOTICE_S", 0.0)
    analyze_tidy(table(6, 5))
    assert capsys.readouterr().err == ("leapt-study: 6 subjects x 5 conditions: 10 pairwise comparisons (paired t, "
                                       "Wilcoxon, Bayes factor); this takes about 0 s\n")
    monkeypatch.setattr(cost, "NOTICE_S", 3.0)
    analyze_tidy(table(6, 5))
    assert capsys.readouterr().err == ""
