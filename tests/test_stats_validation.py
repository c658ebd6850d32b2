"""Bad inputs: each is a UserError naming file, column and fix, or an explicit reported handling."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from stats_tables import SRC, refuses, scores, stats_args, tidy
from stats_tables import analyze_tidy as run

from study.analysis.stats import analyze
from study.analysis.tables import read_csv
from study.cli import main
from study.errors import UserError


def test_missing_cell_drops_subject_and_reports_it():
    df = tidy(scores()).drop(index=4)  # s1 has no B
    res = run(df)
    assert res.prepared.dropped_subjects == ["s1"] and res.prepared.n == 5
    assert any("s1" in n for n in res.prepared.notes)
    assert res.to_dict()["input"]["n_dropped"] == 1


def test_missing_cell_refused_on_request():
    refuses(tidy(scores()).drop(index=4), "'s1'", "B", "--missing drop", missing="error")


def test_nan_value_is_a_missing_cell():
    df = tidy(scores())
    df.loc[0, "y"] = np.nan
    assert run(df).prepared.dropped_subjects == ["s0"]


def test_non_numeric_value_refused():
    df = tidy(scores()).astype({"y": object})
    df.loc[3, "y"] = "n/a?"
    refuses(df, "'y'", "non-numeric", "'n/a?'", "row 5")


def test_infinite_value_refused():
    df = tidy(scores())
    df.loc[2, "y"] = np.inf
    refuses(df, "'y'", "infinite")


def test_duplicate_rows_refused_without_aggregation():
    df = tidy(scores())
    df = pd.concat([df, df.iloc[[0]]], ignore_index=True)
    refuses(df, "'s0'", "2 rows", "--aggregate mean")


def test_duplicate_rows_averaged_explicitly():
    y = scores()
    df = tidy(y)
    extra = df.iloc[[0]].assign(y=y[0, 0] + 2.0)
    res = run(pd.concat([df, extra], ignore_index=True), aggregation="mean")
    assert res.prepared.wide.loc["s0", "A"] == pytest.approx(y[0, 0] + 1.0)
    assert res.prepared.aggregation == "mean" and res.prepared.notes


def test_zero_error_variance_refused():
    y = np.arange(5.0)[:, None] + np.array([0.0, 1.0, 3.0])  # additive: no interaction
    refuses(tidy(y), "error", "zero")


def test_all_values_equal_refused():
    refuses(tidy(np.full((5, 3), 2.5)), "every value", "2.5")


@pytest.mark.parametrize("n", [0, 1])
def test_fewer_than_two_subjects_refused(n):
    df = tidy(scores(n=max(n, 1)))
    if n == 0:
        df = df.iloc[:0]
        refuses(df, "no data rows")
    else:
        refuses(df, "at least two subjects")


def test_too_few_subjects_after_dropping():
    df = tidy(scores(n=2)).drop(index=0)
    refuses(df, "after dropping 1 incomplete")


def test_two_identical_conditions_refused():
    y = scores()
    y[:, 2] = y[:, 0]
    refuses(tidy(y), "'A'", "'C'", "identical")


def test_single_condition_refused():
    refuses(tidy(scores(k=1)), "1 level")


def test_fewer_subjects_than_conditions_is_reported_not_nan():
    res = run(tidy(scores(n=3, k=5)))
    s = res.sphericity
    assert not s.testable and "subjects" in s.reason
    assert s.mauchly_w is None and s.p is None
    assert res.correction == "greenhouse-geisser" and math.isfinite(res.reported_p)
    assert any("Mauchly" in n for n in res.prepared.notes)
    json.dumps(res.to_dict(), allow_nan=False)


def test_missing_column_names_available_columns():
    with pytest.raises(UserError, match="column 'score'.*subject, cond, y"):
        analyze(tidy(scores()), "score", "cond", "subject", source=SRC)


def test_empty_subject_label_refused():
    df = tidy(scores()).astype({"subject": object})
    df.loc[1, "subject"] = None
    refuses(df, "'subject'", "row(s) 3")


def test_bad_order_refused():
    refuses(tidy(scores()), "unknown: D", "not listed: C", order=["A", "B", "D"])


def test_order_is_respected():
    res = run(tidy(scores()), order=["C", "A", "B"])
    assert res.prepared.conditions == ["C", "A", "B"]
    assert (res.posthoc[0].a, res.posthoc[0].b) == ("C", "A")


def test_every_result_is_finite_json():
    out = run(tidy(scores(n=8, k=4))).to_dict()
    json.dumps(out, allow_nan=False)  # raises on NaN or infinity


def test_the_result_holds_figures_and_the_apa_sentences_are_added_by_presentation():
    from study.analysis import apa

    res = run(tidy(scores(n=8, k=4)))
    assert "apa" not in res.to_dict()
    assert apa.lines(res) == {"omnibus": apa.omnibus_line(res), "sphericity": apa.sphericity_line(res),
                              "friedman": apa.friedman_line(res)}


def test_csv_errors(tmp_path):
    with pytest.raises(UserError, match="does not exist"):
        read_csv(str(tmp_path / "nope.csv"))
    p = tmp_path / "x.csv"
    p.write_text("subject,cond,y\ns0,A,1\ns0,B,abc\ns1,A,2\ns1,B,3\n")
    rc = main(stats_args(p))
    assert rc == 2


def test_bad_alpha_and_padjust_refused():
    with pytest.raises(UserError, match="--alpha"):
        run(tidy(scores()), alpha=1.5)
    with pytest.raises(UserError, match="--padjust"):
        run(tidy(scores()), padjust="fdr")
