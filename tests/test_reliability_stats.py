"""`leapt-study stats` on bad and extreme input: exit 2 with one sentence naming the file, or a
correct result (docs/RELIABILITY.md, "Input kinds"); memory proportional to the data; the F test
agrees with statsmodels AnovaRM (kept here, out of the hot path)."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest
from reliability_env import refused
from stats_tables import analyze_tidy, finite_json, scores, tidy
from stats_tables import stats_args as stats
from statsmodels.stats.anova import AnovaRM

from study.analysis.anova import rm_anova
from study.analysis.tables import prepare
from study.cli import main


# ---- table-driven: inputs that are refused ---------------------------------------------------
def _dir(tmp_path):
    d = tmp_path / "adir"
    d.mkdir()
    return stats(d), None, "is a folder"


def _out_missing_folder(tmp_path):
    src = tmp_path / "t.csv"
    tidy(scores()).to_csv(src, index=False)
    return stats(src, "--out", str(tmp_path / "nope" / "r.json")), "nope/r.json", "does not exist"


def _out_is_input(tmp_path):
    src = tmp_path / "t.csv"
    tidy(scores()).to_csv(src, index=False)
    return stats(src, "--out", str(src), "--force"), str(src), "is the input file"


def _out_foreign_file(tmp_path):
    src = tmp_path / "t.csv"
    tidy(scores()).to_csv(src, index=False)
    (tmp_path / "notes.txt").write_text("my notes\n")
    return stats(src, "--out", str(tmp_path / "notes.txt")), "notes.txt", "--force"


def _out_is_folder(tmp_path):
    src = tmp_path / "t.csv"
    tidy(scores()).to_csv(src, index=False)
    return stats(src, "--out", str(tmp_path)), str(tmp_path), "is a folder"


def _not_utf8(tmp_path):
    src = tmp_path / "t.csv"
    src.write_bytes("subject,cond,y\nS\xe9,a,1\n".encode("latin-1"))
    return stats(src), None, "UTF-8"


def _overflow(tmp_path):
    src = tmp_path / "t.csv"
    tidy(scores(scale=1e200)).to_csv(src, index=False)
    return stats(src, "--json"), None, "overflow"


def _underflow(tmp_path):
    src = tmp_path / "t.csv"
    tidy(scores(scale=1e-200)).to_csv(src, index=False)
    return stats(src, "--json"), None, "underflow"


def _constant_large(tmp_path):
    src = tmp_path / "t.csv"
    tidy(np.full((5, 3), 1e200)).to_csv(src, index=False)
    return stats(src), None, "no variance"


REFUSED = [("a folder as FILE", _dir), ("--out in a missing folder", _out_missing_folder),
           ("--out onto the input", _out_is_input), ("--out onto a file stats did not write", _out_foreign_file),
           ("--out onto a folder", _out_is_folder), ("not UTF-8", _not_utf8),
           ("values of 1e200", _overflow), ("values of 1e-200", _underflow),
           ("constant 1e200", _constant_large)]


@pytest.mark.parametrize("case, make", REFUSED, ids=[c[0] for c in REFUSED])
def test_refused_with_one_sentence(tmp_path, capsys, case, make):
    argv, named, words = make(tmp_path)
    refused(tmp_path, argv, capsys, named or argv[1], words)


# ---- table-driven: edge inputs that are valid -------------------------------------------------
def test_two_subjects_give_finite_json_with_null_for_undefined_hf(tmp_path, capsys):
    src = tmp_path / "t.csv"
    tidy(scores(n=2, k=3)).to_csv(src, index=False)
    assert main(stats(src, "--json")) == 0
    out = finite_json(capsys.readouterr().out)
    assert out["sphericity"]["eps_hf_uncapped"] is None and out["sphericity"]["eps_hf"] == 1.0
    assert out["sphericity"]["testable"] is False


@pytest.mark.parametrize("scale", [1e-13, 1e-100, 1e100, 1e150])
def test_tiny_and_huge_scales_give_the_unit_scale_result(tmp_path, capsys, scale):
    src = tmp_path / "t.csv"
    tidy(scores(n=7, k=4, seed=2) * scale).to_csv(src, index=False)
    assert main(stats(src, "--json")) == 0
    out = finite_json(capsys.readouterr().out)
    ref = analyze_tidy(tidy(scores(n=7, k=4, seed=2)), source=None)
    assert out["anova"]["F"] == pytest.approx(ref.anova.F, rel=1e-9)
    assert out["sphericity"]["mauchly_w"] == pytest.approx(ref.sphericity.mauchly_w, rel=1e-9)
    assert out["anova"]["ss_error"] == pytest.approx(ref.anova.ss_error * scale**2, rel=1e-9)


def test_out_overwrites_only_its_own_earlier_output(tmp_path, capsys):
    src = tmp_path / "t.csv"
    tidy(scores()).to_csv(src, index=False)
    for fmt in (["--json"], []):
        out = tmp_path / f"r{len(fmt)}.txt"
        assert main(stats(src, *fmt, "--out", str(out))) == 0
        first = out.read_bytes()
        assert main(stats(src, *fmt, "--out", str(out))) == 0  # its own output: replaced
        assert out.read_bytes() == first and not list(tmp_path.glob("*.tmp"))
    (tmp_path / "mine.txt").write_text("keep me")
    assert main(stats(src, "--out", str(tmp_path / "mine.txt"), "--force")) == 0
    assert "Repeated-measures ANOVA" in (tmp_path / "mine.txt").read_text()


# ---- the F test against AnovaRM, and memory proportional to the data ---------------------------
@pytest.mark.parametrize("seed, n, k", [(0, 5, 2), (1, 8, 3), (2, 12, 4), (3, 30, 5), (4, 3, 6)])
def test_f_agrees_with_anovarm(seed, n, k):
    df = tidy(scores(n=n, k=k, seed=seed))
    ref = AnovaRM(df, depvar="y", subject="subject", within=["cond"]).fit().anova_table.iloc[0]
    a = rm_anova(prepare(df, "y", "cond", "subject").wide)
    assert (a.df1, a.df2) == (ref["Num DF"], ref["Den DF"])
    assert a.F == pytest.approx(ref["F Value"], rel=1e-10)
    assert a.p == pytest.approx(ref["Pr > F"], rel=1e-8, abs=1e-300)


def _peak_bytes(n: int) -> int:
    df = tidy(scores(n=n, k=5, seed=1)).astype({"y": str})
    tracemalloc.start()
    try:
        analyze_tidy(df, source=None)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_memory_grows_linearly_with_subjects():
    # AnovaRM's subject dummies grew memory with n^2 (2,000 subjects: 1.3 GB); 4x the subjects
    # must cost at most about 4x the memory, and 4,000 x 5 stays far below 1 GB.
    small, large = _peak_bytes(1000), _peak_bytes(4000)
    assert large < 6 * small, (small, large)
    assert large < 200e6, large
