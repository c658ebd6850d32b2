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
    assert "0.950 ± 0.071" in line and line.endswith("| met |")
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


def _balanced(rng, shift: float, episodes_per_cell: int = 4) -> pd.DataFrame:
    rows = []
    for e in range(3 * episodes_per_cell):
        hidden = f"cell {e % 3}"
        for method, level in (("leapt_gru", shift + 0.1 * (e % 3)), ("bayes_limit", 0.0)):
            for step in range(3):
                rows.append({"task": "fetch_tool", "condition": "c", "hidden": hidden, "method": method, "episode": e,
                             "step": step, "measure": "belief_pt_kl", "value": level + rng.normal(0, 0.05)})
    return pd.DataFrame(rows)


def test_bootstrap_ci_covers_the_figure_and_decides_only_off_the_target():
    import numpy as np

    from study.evaluation.targets import target_rows

    rng = np.random.default_rng(0)
    near, far = _balanced(rng, 0.1), _balanced(rng, 0.5)  # target: gap <= 0.2
    (r_near,) = [r for r in target_rows([near]) if r.key == "fetch_tool/gap/leapt_gru"]
    assert r_near.low < r_near.mean < r_near.high and r_near.high - r_near.low > 0
    assert r_near.verdict == "undecided"  # mean 0.2: the CI straddles the target
    (r_far,) = [r for r in target_rows([far]) if r.key == "fetch_tool/gap/leapt_gru"]
    assert r_far.verdict.startswith("missed by 0.4")
    (r_low,) = [r for r in target_rows([_balanced(rng, -0.1)]) if r.key == "fetch_tool/gap/leapt_gru"]
    assert r_low.verdict == "met"


def test_bootstrap_resamples_within_hidden_states():
    """Every draw keeps the plan's balance: each hidden state's episodes are drawn as often as it has."""
    import numpy as np

    from study.evaluation.uncertainty import bootstrap_weights

    strata = np.array(["a", "a", "b", "b", "b", "c"])
    w = bootstrap_weights(strata, draws=500, seed=1)
    for s, n in (("a", 2), ("b", 3), ("c", 1)):
        assert (w[:, strata == s].sum(axis=1) == n).all()
    assert w[:, strata == "b"].std() > 0  # it does resample
