"""The science issue's target figures from evaluation rows (study.evaluation.targets)."""

import pandas as pd
import pytest

from study.evaluation.targets import _verdict, kl_markdown, target_figures, targets_markdown


def _rows(values: dict[str, list[float]], limit: list[float], task: str = "fetch_tool") -> pd.DataFrame:
    rows = []
    for method, vals in {**values, "bayes_limit": limit}.items():
        for step, v in enumerate(vals):
            rows.append({"task": task, "condition": "c", "method": method, "episode": 0, "step": step,
                         "measure": "belief_pt_kl", "value": v})
    return pd.DataFrame(rows)


def test_gap_and_wins_count_only_steps_with_several_classes():
    df = _rows({"leapt_transformer": [0.3, 0.5, 0.9, 0.1], "leapt_gru": [0.4, 0.2, 1.5, 0.0],
                "baseline_s": [1.0, 1.0, 0.5, 0.0], "baseline_d": [2.0, 2.0, 2.0, 0.0]},
               limit=[0.02, 0.02, 0.02, 0.0])  # the last step has one class: not counted
    f = target_figures(df)
    assert f["fetch_tool/gap/leapt_transformer"] == pytest.approx((0.3 + 0.5 + 0.9 + 0.1) / 4 - 0.015)
    assert f["fetch_tool/gap/leapt_gru"] == pytest.approx((0.4 + 0.2 + 1.5) / 4 - 0.015)
    assert f["fetch_tool/wins"] == pytest.approx(2 / 3)  # step 2: Baseline-S (0.5) beats both LEAPT


def test_false_belief_accuracy_and_verdicts_over_seeds():
    rows = [{"task": "false_belief", "condition": cond, "method": m, "episode": e, "step": 4,
             "measure": "fb_cond_accuracy", "value": v}
            for e, (cond, m, v) in enumerate([("switched", "leapt_gru", 1.0), ("switched", "baseline_s", 0.0),
                                               ("not_switched", "leapt_gru", 0.9)])]
    a, b = pd.DataFrame(rows), pd.DataFrame(rows)
    b.loc[0, "value"] = 0.9
    f = target_figures(a)
    assert f["false_belief/fb/switched/leapt_gru"] == 1.0 and f["false_belief/fb/switched/baseline_s"] == 0.0
    table = targets_markdown([a, b])
    line = next(ln for ln in table.splitlines() if "switched/leapt_gru" in ln and "not_" not in ln)
    assert "0.950 ± 0.071" in line and "met" in line
    miss = next(ln for ln in table.splitlines() if "not_switched/leapt_gru" in ln)
    assert "missed by 0.05" in miss


def test_kl_table_reports_mean_and_sd_over_evaluations():
    a = _rows({"leapt_gru": [1.0, 1.0]}, limit=[0.0, 0.0])
    b = _rows({"leapt_gru": [3.0, 3.0]}, limit=[0.0, 0.0])
    table = kl_markdown([a, b], methods=("leapt_gru",))
    assert "| fetch_tool | belief_pt | 2.000 ± 1.414 |" in table


def test_a_miss_under_a_hundredth_is_not_printed_as_zero():
    """0.795 wins against the 0.8 target is a miss; with two decimals it read "missed by 0.00"."""
    assert _verdict("table_assembly/wins", 0.795) == "missed by 0.005"
    assert _verdict("table_assembly/wins", 0.75) == "missed by 0.05"
    assert _verdict("table_assembly/wins", 0.8) == "met"
