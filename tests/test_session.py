"""Study sessions end to end: recordings, results, resume after SIGKILL (bad protocols:
test_reliability_protocol.py)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from study.cli import main
from study.recording.verify import read_entities, verify_recording

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "protocols" / "smoke.toml"


@pytest.fixture(scope="module")
def finished(ckpt, tmp_path_factory):
    out = tmp_path_factory.mktemp("study") / "smoke"
    assert main(["run", str(SMOKE), "--out", str(out), "--checkpoints", str(ckpt), "--jobs", "1"]) == 0
    return out


def test_session_writes_recordings_results_and_report(finished):
    df = pd.read_csv(finished / "results.csv")
    assert set(df.participant) == {"S01", "S02"}
    assert set(df.method) == {"leapt_transformer", "leapt_gru", "baseline_s", "baseline_d"}
    assert set(df.measure) == {"robot_belief_kl", "human_belief_kl", "human_belief_consistent"}
    # one row per participant x task x method x episode x step x measure: T=5 and T=10 steps
    per = df.groupby(["participant", "task", "method", "measure"]).size()
    assert set(per.xs("fetch_tool", level="task")) == {5} and set(per.xs("table_assembly", level="task")) == {10}
    assert df.value.notna().all() and (df[df.measure.str.endswith("kl")].value >= 0).all()
    assert (finished / "report.md").exists() and (finished / "report.html").exists()


def test_every_entity_of_the_layout_is_there_for_every_step(finished):
    for pid in ("S01", "S02"):
        path = finished / f"{pid}.rrd"
        verify_recording(path)
        entities = read_entities(path)
        for task, steps in (("fetch_tool", 5), ("table_assembly", 10)):
            wanted = [f"/{task}/cameras/robot", f"/{task}/cameras/human", f"/{task}/cameras/world",
                      f"/{task}/truth/robot_belief", f"/{task}/truth/human_belief"]
            for m in ("leapt_transformer", "leapt_gru", "baseline_s", "baseline_d"):
                wanted += [f"/{task}/methods/{m}/robot_belief", f"/{task}/methods/{m}/human_belief",
                           f"/{task}/methods/{m}/human_view", f"/{task}/metrics/kl/human_belief/{m}",
                           f"/{task}/metrics/kl/robot_belief/{m}"]
            counts = {e: len(entities.get(e, ())) for e in wanted}
            assert all(c == steps for c in counts.values()), counts


def test_rerun_of_a_finished_study_skips_everything(finished, ckpt, monkeypatch):
    import multiprocessing

    def no_workers(*args, **kwargs):
        raise AssertionError("a rerun of a finished study started a worker pool")

    monkeypatch.setattr(multiprocessing, "get_context", no_workers)  # decided in the parent
    before = (finished / "results.csv").read_bytes()
    assert main(["run", str(SMOKE), "--out", str(finished), "--checkpoints", str(ckpt), "--no-report",
                 "--jobs", "2"]) == 0
    assert (finished / "results.csv").read_bytes() == before


def test_sigkill_mid_episode_then_rerun_gives_identical_results(finished, ckpt, tmp_path):
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "study.cli", "run", str(SMOKE), "--out", str(out), "--checkpoints", str(ckpt),
           "--jobs", "1", "--no-report"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    # Kill once the first participant has finished an episode and its recording is being written.
    part = out / "parts" / "S01.csv"
    deadline = time.monotonic() + 300
    while not part.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.3)
    assert proc.poll() is None, "the session ended before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (out / "results.csv").exists()
    assert main(cmd[3:]) == 0
    assert (out / "results.csv").read_bytes() == (finished / "results.csv").read_bytes()
    assert (out / "trials.csv").read_bytes() == (finished / "trials.csv").read_bytes()
    for pid in ("S01", "S02"):
        verify_recording(out / f"{pid}.rrd")


@pytest.mark.parametrize("mode", ["beliefs", "none"])
def test_record_setting_keeps_the_results_and_drops_what_it_says(finished, ckpt, tmp_path, mode):
    """record = "beliefs": a verified .rrd with the dialogue, beliefs and KL but no image streams,
    and smaller than the full one (Rerun's per-chunk overhead stays); record = "none": no .rrd at all.
    results.csv is the same."""
    protocol = tmp_path / "smoke.toml"
    protocol.write_text(SMOKE.read_text().replace('model_preset = "pilot"', f'model_preset = "pilot"\nrecord = "{mode}"'))
    out = tmp_path / "out"
    assert main(["run", str(protocol), "--out", str(out), "--checkpoints", str(ckpt), "--jobs", "1"]) == 0
    assert (out / "results.csv").read_bytes() == (finished / "results.csv").read_bytes()
    report = (out / "report.md").read_text()
    if mode == "none":
        assert not list(out.glob("*.rrd"))
        assert 'record = "none"' in report and "is missing" not in report
        return
    for pid in ("S01", "S02"):
        path = out / f"{pid}.rrd"
        verify_recording(path)
        entities = read_entities(path)
        images = {f"/{t}/{where}" for t in ("fetch_tool", "table_assembly") for c in ("robot", "human", "world")
                  for where in (f"cameras/{c}", f"world/cameras/{c}/image")}
        assert not images & set(entities)
        assert not any(e.endswith("/human_view") for e in entities)
        assert len(entities["/fetch_tool/methods/leapt_gru/robot_belief"]) == 5
        assert len(entities["/table_assembly/metrics/kl/human_belief/baseline_d"]) == 10
        # the camera frames are stored once, compressed, and the recording is compacted when it
        # closes, so they are a small share of the full file; without them it is still smaller
        assert path.stat().st_size < (finished / f"{pid}.rrd").stat().st_size


def test_each_step_carries_its_dialogue(finished):
    """query, answer, honest_answer and response_time: one exchange per step, the same on every
    row of that step, empty where the robot asked nothing; a participant without noise always
    answers honestly, the noisy one (error_rate 0.2, coarse_rate 0.3) not always."""
    from study.results import DIALOGUE_FIELDS
    from study.results import SESSION_FIELDS as RESULT_FIELDS

    df = pd.read_csv(finished / "results.csv", keep_default_na=False, dtype=str)
    assert tuple(df.columns) == RESULT_FIELDS + DIALOGUE_FIELDS
    per_step = df.groupby(["participant", "task", "episode", "step"])[list(DIALOGUE_FIELDS)].nunique()
    assert (per_step == 1).all().all()
    steps = df.drop_duplicates(["participant", "task", "episode", "step"])
    asked = steps[steps["query"] != ""]
    assert (steps[steps["step"] == "0"]["query"] == "").all()
    assert ((steps["query"] == "") == (steps["answer"] == "")).all() and len(asked) > 0
    assert (asked["honest_answer"] != "").all() and (asked["response_time"].astype(float) > 0).all()
    honest = asked["answer"] == asked["honest_answer"]
    assert honest[asked.participant == "S01"].all()
    assert not honest[asked.participant == "S02"].all()


def test_the_report_breaks_the_dv_down_by_answer(finished):
    """The report's by-answer table counts the steps of each kind as results.csv has them."""
    from study.analysis.answers import answer_kind, by_answer

    df = pd.read_csv(finished / "results.csv", keep_default_na=False, dtype={"value": float})
    methods = ["leapt_transformer", "leapt_gru", "baseline_s", "baseline_d"]
    for task in ("fetch_tool", "table_assembly"):
        rows = by_answer(df, task, "human_belief_kl", methods)
        steps = df[(df.task == task)].drop_duplicates(["participant", "episode", "step"])
        counts = answer_kind(steps).value_counts()
        assert {int(r[1]) for r in rows} == set(counts.to_numpy().tolist())
        sub = df[(df.task == task) & (df.measure == "human_belief_kl") & (df.method == "leapt_gru")]
        none = sub[sub["query"] == ""].value.mean()
        assert float(next(r for r in rows if r[0] == "nothing asked")[3]) == pytest.approx(none, abs=5e-4)
    assert "By the participant's answer" in (finished / "report.md").read_text()


def test_the_manifest_reads_back_as_written(finished):
    """session.json is one dataclass (study.manifest): read back, it gives the same JSON object."""
    import json

    from study.manifest import SessionManifest

    raw = json.loads((finished / "session.json").read_text())
    manifest = SessionManifest.read(finished / "session.json")
    assert manifest.to_dict() == raw and list(manifest.to_dict()) == list(raw)
    assert [p.id for p in manifest.participants] == ["S01", "S02"] and not manifest.query_design
    assert manifest.measures == ["robot_belief_kl", "human_belief_kl", "human_belief_consistent"]
