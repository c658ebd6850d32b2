"""`leapt-study report` on a seeded demo recordings folder, and manifest/results validation."""

from __future__ import annotations

import json
import re

import numpy as np
import pandas as pd
import pingouin as pg
import pytest
from demo_results import write_demo_results
from scipy import stats as sps

from study.analysis.report import write_report
from study.analysis.report_figures import step_curves
from study.cli import main
from study.errors import UserError


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = tmp_path_factory.mktemp("report")
    rec = write_demo_results(root / "rec", seed=3, n_participants=10, episodes=2, steps=6)
    out = root / "out"
    assert main(["report", str(rec), "--out", str(out)]) == 0
    return rec, out


def test_both_files_written(built):
    _, out = built
    md = (out / "report.md").read_text(encoding="utf-8")
    page = (out / "report.html").read_text(encoding="utf-8")
    for section in ("Design and counterbalancing", "Participants", "Descriptives",
                    "Sphericity", "Post-hoc", "Fetch-Tool", "Table-Assembly"):
        assert section in md and section in page
    for link in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md):
        assert (out / link).is_file()
    assert len(re.findall(r"!\[", md)) == 4  # box + curves per task


def test_html_is_self_contained(built):
    page = (built[1] / "report.html").read_text(encoding="utf-8")
    assert page.count("src='data:image/svg+xml;base64,") == 4
    assert not re.search(r"(src|href)=['\"]https?://", page)
    assert "<link" not in page and "<script" not in page


def test_recordings_linked_with_rerun_command(built):
    rec, out = built
    session = json.loads((rec / "session.json").read_text())
    page = (out / "report.html").read_text(encoding="utf-8")
    md = (out / "report.md").read_text(encoding="utf-8")
    for p in session["participants"]:
        assert f"href='../rec/{p['recording']}'" in page
        assert f"rerun {rec / p['recording']}" in md and f"rerun {rec / p['recording']}" in page


def test_omnibus_lines_match_pingouin(built):
    rec, out = built
    md = (out / "report.md").read_text(encoding="utf-8")
    df = pd.read_csv(rec / "results.csv")
    dv = (df[df["measure"] == "human_belief_kl"]
          .groupby(["participant", "task", "method"])["value"].mean().reset_index())
    for task, name in (("fetch_tool", "Fetch-Tool"), ("table_assembly", "Table-Assembly")):
        ref = pg.rm_anova(data=dv[dv["task"] == task], dv="value", within="method",
                          subject="participant", effsize="np2", correction=True).iloc[0]
        assert ref["sphericity"] and ref["p_unc"] < 0.001  # seed 3: uncorrected line expected
        eta = f"{ref['np2']:.2f}".lstrip("0")
        expected = f"{name}: F(3, 27) = {ref['F']:.2f}, p < .001, η²p = {eta}"
        assert expected in md, expected


def test_step_curves_mean_and_ci(built):
    """The mean over participants (episodes averaged first) and, for a KL, the percentile
    bootstrap CI (as scipy's, to Monte-Carlo precision), never outside the data."""
    rec, _ = built
    df = pd.read_csv(rec / "results.csv")
    cur = step_curves(df, "fetch_tool", "human_belief_kl")
    sub = df[(df["task"] == "fetch_tool") & (df["measure"] == "human_belief_kl")
             & (df["method"] == "baseline_d") & (df["step"] == 2)]
    per = sub.groupby("participant")["value"].mean().to_numpy()
    ref = sps.bootstrap((per,), np.mean, n_resamples=20_000, method="percentile", rng=0).confidence_interval
    row = cur[(cur["method"] == "baseline_d") & (cur["step"] == 2)].iloc[0]
    assert row["n"] == 10 and row["mean"] == pytest.approx(per.mean(), abs=1e-12)
    assert per.min() <= row["lo"] < row["mean"] < row["hi"] <= per.max()
    assert [row["lo"], row["hi"]] == pytest.approx([ref.low, ref.high], abs=0.15 * sps.sem(per))
    assert cur.equals(step_curves(df, "fetch_tool", "human_belief_kl"))  # seeded


def test_default_out_is_the_folder(tmp_path):
    rec = write_demo_results(tmp_path / "r", seed=0, n_participants=4, episodes=1, steps=3)
    md, page = write_report(rec)
    assert md.parent == rec and page.is_file()


@pytest.fixture
def demo(tmp_path):
    return write_demo_results(tmp_path / "rec", seed=5, n_participants=5, episodes=1, steps=3)


def _edit_session(rec, fn):
    path = rec / "session.json"
    s = json.loads(path.read_text())
    fn(s)
    path.write_text(json.dumps(s))


@pytest.mark.parametrize("edit,field", [
    (lambda s: s.pop("dv"), "'dv'"),
    (lambda s: s.update(episodes_per_task="two"), "'episodes_per_task'"),
    (lambda s: s["participants"][1].pop("recording"), "'participants[1].recording'"),
    (lambda s: s["participants"][0].update(kind="robot"), "'participants[0].kind'"),
    (lambda s: s["participants"][0].update(task_order=["fetch_tool"]),
     "'participants[0].task_order'"),
    (lambda s: s.update(participants=[]), "'participants'"),
])
def test_bad_manifest_names_file_and_field(demo, edit, field):
    _edit_session(demo, edit)
    with pytest.raises(UserError) as err:
        write_report(demo, demo / "out")
    assert "session.json" in str(err.value) and field in str(err.value)


def test_missing_manifest(tmp_path):
    (tmp_path / "results.csv").write_text("x\n")
    with pytest.raises(UserError, match="session.json is missing"):
        write_report(tmp_path)


def test_unbalanced_results_refused(demo):
    df = pd.read_csv(demo / "results.csv")
    keep = ~((df["participant"] == "P03") & (df["task"] == "table_assembly")
             & (df["method"] == "leapt_gru"))
    df[keep].to_csv(demo / "results.csv", index=False)
    with pytest.raises(UserError) as err:
        write_report(demo, demo / "out")
    msg = str(err.value)
    assert "results.csv" in msg and "'P03'" in msg and "'leapt_gru'" in msg


def test_unknown_participant_and_bad_value_refused(demo):
    df = pd.read_csv(demo / "results.csv")
    df.loc[0, "participant"] = "P99"
    df.to_csv(demo / "results.csv", index=False)
    with pytest.raises(UserError, match="column 'participant' has P99"):
        write_report(demo, demo / "out")
    df.loc[0, "participant"] = "P01"
    df["value"] = df["value"].astype(object)
    df.loc[4, "value"] = "oops"
    df.to_csv(demo / "results.csv", index=False)
    with pytest.raises(UserError, match="column 'value'.*line 6"):
        write_report(demo, demo / "out")


def test_missing_column_and_cli_exit(demo, capsys):
    df = pd.read_csv(demo / "results.csv").drop(columns=["step"])
    df.to_csv(demo / "results.csv", index=False)
    assert main(["report", str(demo)]) == 2
    assert "lacks column(s) step" in capsys.readouterr().err


def test_demo_has_true_effect_and_is_seeded(tmp_path):
    a = pd.read_csv(write_demo_results(tmp_path / "a", seed=9, n_participants=3) / "results.csv")
    b = pd.read_csv(write_demo_results(tmp_path / "b", seed=9, n_participants=3) / "results.csv")
    pd.testing.assert_frame_equal(a, b)
    means = a[a["measure"] == "human_belief_kl"].groupby("method")["value"].mean()
    assert np.all(np.diff(means[["leapt_transformer", "leapt_gru", "baseline_s",
                                 "baseline_d"]].to_numpy()) > 0)


def test_a_1000_participant_report_stays_a_summary(tmp_path):
    """Summaries and figures, not one line per participant: the recordings list stops at 24 and
    unusable recordings are one warning."""
    rec = write_demo_results(tmp_path / "big", seed=1, n_participants=1000, episodes=1, steps=3)
    (rec / "P07.rrd").write_bytes(b"not empty")  # one usable recording among the empty demo files
    md, _ = write_report(rec, rec)
    text = md.read_text()
    assert len(text.splitlines()) < 300  # about 110 per task (with the mixed model), none per participant
    assert "… and 976 more recordings" in text
    assert text.count("Warning:") == 1 and "recordings are unusable" in text


def test_the_report_shows_the_anova_the_mixed_model_and_bayes_factors_side_by_side(built):
    from study.analysis.mixed import fit_mixed
    from study.analysis.report_mixed import episode_cells

    rec, out = built
    md = (out / "report.md").read_text(encoding="utf-8")
    page = (out / "report.html").read_text(encoding="utf-8")
    for text in ("Statistical methods", "Mixed-effects model", "The analyses side by side", "<th>BF10</th>",
                 "Omnibus (mixed model)", "Episode within participant (intercept)", "extreme evidence for H1"):
        assert text.removeprefix("<th>").removesuffix("</th>") in md and text in page, text
    assert "| d_z | BF10 | Evidence |" in md  # in the post-hoc table
    assert md.count("The RM-ANOVA and the mixed model ") == 2  # one sentence per task
    df = pd.read_csv(rec / "results.csv")
    methods = ["leapt_transformer", "leapt_gru", "baseline_s", "baseline_d"]
    fit = fit_mixed(episode_cells(df, "fetch_tool", "human_belief_kl", methods), "value", "method",
                    "participant", "episode", methods)
    fe = fit.fixed[1]
    assert (f"| LEAPT-GRU – LEAPT-Transformer | {fe.estimate:.3f} | {fe.se:.3f} | "
            f"[{fe.ci95_low:.3f}, {fe.ci95_high:.3f}] |") in md


def test_the_answer_tables_come_from_trials_csv(tmp_path):
    rec = write_demo_results(tmp_path / "rec", seed=2, n_participants=4, episodes=1, steps=3)
    rows = [{"study": "demo", "participant": p, "task": "fetch_tool", "condition": "scripted",
             "human_pose": "default", "episode": 0, "step": 1, "query": "colour", "answer": "colour:red",
             "honest_answer": "colour:red" if p != "P02" else "colour:blue", "agree": p != "P02",
             "response_time": 1.5, "practice": False} for p in ("P01", "P02", "P03", "P04")]
    pd.DataFrame(rows).to_csv(rec / "trials.csv", index=False)
    md = write_report(rec, rec)[0].read_text(encoding="utf-8")
    assert "| colour | 4 | 75 | 1.50 |" in md  # exchanges, honest answers (%), median RT
    assert "| answered otherwise (a wrong or coarse answer) | 1 |" in md
    assert "| nothing asked | 8 |" in md  # steps 0 and 2 of the four participants
