"""A resume never mixes configurations or damaged files into results.csv: a seed, code version or
model file other than the one session.json records stops it with one sentence before any
participant runs; a finished part cut short or edited, or a truncated recording, no longer matches
the sha256 in its `.done` marker, so that participant is run again (one line says so) and the
final results.csv is byte-identical to an uninterrupted run's."""

from __future__ import annotations

import csv
import hashlib
import io
import json
import shutil
from pathlib import Path

import pytest
import torch
from reliability_env import one_sentence

from leapt.train import content_checksum
from study import results
from study.cli import main
from study.errors import UserError
from study.recording.verify import verify_recording
from study.session import folder
from study.session.integrity import damage
from study.session.protocol.load import load_protocol

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "protocols" / "smoke.toml"
WAY_OUT = ("resuming would mix two configurations in one results.csv, so nothing was run; "
           "pass --fresh to start over or choose a new --out")


def run_args(out: Path, models: Path, *extra: str) -> list[str]:
    return ["run", str(SMOKE), "--out", str(out), "--models", str(models), "--jobs", "1", "--no-report", *extra]


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def snapshot(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def finished(ckpt, tmp_path_factory):
    """An uninterrupted smoke session (seed 7): the reference every case is held to."""
    out = tmp_path_factory.mktemp("study") / "smoke"
    assert main(run_args(out, ckpt)) == 0
    return out


@pytest.fixture
def session(finished, tmp_path):
    """A copy of the finished session to damage."""
    out = tmp_path / "smoke"
    shutil.copytree(finished, out)
    return out


def test_each_marker_holds_the_checksums_of_its_part_and_recording(finished, ckpt):
    for pid in ("S01", "S02"):
        marker = json.loads((finished / "parts" / f"{pid}.done").read_text())
        assert marker["part_sha256"] == sha(finished / "parts" / f"{pid}.csv")
        assert marker["trials_sha256"] == sha(finished / "parts" / f"{pid}.trials.csv")
        assert marker["recording_sha256"] == sha(finished / f"{pid}.rrd")
    manifest = json.loads((finished / "session.json").read_text())
    assert manifest["seed"] == 7 and manifest["overrides"] == {}
    assert manifest["model_files"]["fetch_tool/leapt_gru.pt"] == sha(ckpt / "fetch_tool" / "leapt_gru.pt")
    assert manifest["model_files"]["classifiers/table_assembly_world.pt"] == sha(
        ckpt / "classifiers" / "table_assembly_world.pt")
    assert len(manifest["model_files"]) == 2 * (4 + 1 + 1)  # per task: four methods, d_chi, the classifier


def test_a_resume_with_another_seed_stops_before_any_participant(session, ckpt, capsys):
    """The reproduction: S02's part removed, then the same folder resumed with --seed 5."""
    for path in (session / "parts").glob("S02.*"):
        path.unlink()
    before = snapshot(session)
    capsys.readouterr()
    assert main(run_args(session, ckpt, "--seed", "5")) == 2
    assert one_sentence(capsys.readouterr().err) == (
        f"leapt-study run: error: {session}: cannot resume: its session.json records seed 7 but this run has "
        f"seed 5 (--seed 5); {WAY_OUT}")
    assert snapshot(session) == before  # S02 did not run, nothing was written


def test_session_json_records_the_seed_override(ckpt, tmp_path):
    protocol, out = load_protocol(SMOKE), tmp_path / "s5"
    folder.prepare(protocol, out, checkpoints=ckpt, seed=5)
    manifest = json.loads((out / "session.json").read_text())
    assert manifest["seed"] == 5 and manifest["overrides"] == {"seed": 5}
    with pytest.raises(UserError) as err:  # resumed without --seed: the protocol's 7
        folder.prepare(protocol, out, checkpoints=ckpt)
    assert str(err.value) == (f"{out}: cannot resume: its session.json records seed 5 but this run has seed 7 "
                              f"(the protocol's study.seed); {WAY_OUT}")


def _retrained(models: Path, rel: str) -> None:
    """Replace one model by a slightly different one, as a retraining would (a valid checkpoint)."""
    ck = torch.load(models / rel, map_location="cpu", weights_only=True)
    name = next(k for k, v in ck["state_dict"].items() if v.is_floating_point())
    ck["state_dict"][name] = ck["state_dict"][name] + 0.01
    ck["content_checksum"] = content_checksum(ck["state_dict"])
    torch.save(ck, models / rel)


@pytest.mark.parametrize("change", ["code version", "model file"])
def test_a_resume_with_other_code_or_models_stops_before_any_participant(session, ckpt, tmp_path, capsys,
                                                                         monkeypatch, change):
    (session / "parts" / "S02.done").unlink()  # S02 unfinished: a resume would run it
    before = snapshot(session)
    models = ckpt
    if change == "code version":
        old = json.loads((session / "session.json").read_text())["code_version"]
        monkeypatch.setattr(folder, "code_version", lambda: "9.9.9+gfeedbee")
        want = f"code version {old} but this run has 9.9.9+gfeedbee"
    else:
        models = tmp_path / "models"
        shutil.copytree(ckpt, models)
        _retrained(models, "fetch_tool/leapt_gru.pt")
        want = (f"model file fetch_tool/leapt_gru.pt with sha256 {sha(ckpt / 'fetch_tool/leapt_gru.pt')[:12]} "
                f"but this run has {sha(models / 'fetch_tool/leapt_gru.pt')[:12]}")
    capsys.readouterr()
    assert main(run_args(session, models)) == 2
    assert one_sentence(capsys.readouterr().err) == (
        f"leapt-study run: error: {session}: cannot resume: its session.json records {want}; {WAY_OUT}")
    assert snapshot(session) == before


def _cut(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _edit_cell(path: Path, column: str, new: str, other: str) -> None:
    """Set ``column`` of the first row to ``new`` (``other`` where it already holds ``new``)."""
    rows = list(csv.reader(io.StringIO(path.read_text(encoding="utf-8"))))
    i = rows[0].index(column)
    rows[1][i] = new if rows[1][i] != new else other
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(rows)
    path.write_text(buf.getvalue(), encoding="utf-8")


def _edit(path: Path) -> None:
    _edit_cell(path, "value", "0.5", "0.25")


def _edit_trials(path: Path) -> None:
    _edit_cell(path, "response_time", "9.5", "8.5")


@pytest.mark.parametrize("damaged, spoil", [("parts/S01.csv", _cut), ("parts/S01.csv", _edit), ("S01.rrd", _cut),
                                            ("parts/S01.trials.csv", _edit_trials)],
                         ids=["part cut in half", "part edited", "recording truncated", "trials part edited"])
def test_a_damaged_participant_is_run_again_and_never_merged(finished, session, ckpt, capsys, damaged, spoil):
    spoil(session / damaged)
    s02 = {name: (session / name).read_bytes()
           for name in ("parts/S02.csv", "parts/S02.trials.csv", "parts/S02.done", "S02.rrd")}
    capsys.readouterr()
    assert main(run_args(session, ckpt)) == 0
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    notices = [ln for ln in captured.err.splitlines() if "will be run again" in ln]
    assert notices == [f"{session / damaged}: does not match the sha256 in {session / 'parts' / 'S01.done'} "
                       "(cut short or edited); participant S01 will be run again"]
    assert "(1 run now, 1 already finished)" in captured.out
    for name in ("results.csv", "trials.csv", "trials.json", "parts/S01.csv", "parts/S01.trials.csv"):
        assert (session / name).read_bytes() == (finished / name).read_bytes(), name
    assert {name: (session / name).read_bytes() for name in s02} == s02  # S02 was not run again
    verify_recording(session / "S01.rrd")
    assert damage(load_protocol(SMOKE), session, "S01") == []


def test_trials_csv_has_one_row_per_exchange_and_a_data_dictionary(finished):
    trials = list(csv.DictReader(io.StringIO((finished / "trials.csv").read_text(encoding="utf-8"))))
    rows = list(csv.DictReader(io.StringIO((finished / "results.csv").read_text(encoding="utf-8"))))
    asked = {(r["participant"], r["task"], r["episode"], r["step"]): (r["query"], r["answer"], r["honest_answer"],
                                                                      r["response_time"])
             for r in rows if r["query"]}
    assert list(trials[0]) == list(results.TRIAL_FIELDS) and len(trials) == len(asked) > 0
    for t in trials:
        key = (t["participant"], t["task"], t["episode"], t["step"])
        assert (t["query"], t["answer"], t["honest_answer"], t["response_time"]) == asked[key]
        assert t["agree"] == str(t["answer"] == t["honest_answer"]) and t["practice"] == "False"
        assert (t["condition"], t["human_pose"]) == ("scripted", "default")
    assert [t["participant"] for t in trials] == sorted(t["participant"] for t in trials)  # protocol order
    sidecar = json.loads((finished / "trials.json").read_text(encoding="utf-8"))
    assert list(sidecar) == list(results.TRIAL_FIELDS)
    assert all(v["Description"] and v["DataType"] for v in sidecar.values())
    assert sidecar["response_time"]["Units"] == "s" and sidecar["agree"]["DataType"] == "boolean"
    assert set(sidecar["agree"]["Levels"]) == set(sidecar["practice"]["Levels"]) == {"True", "False"}
    assert sidecar["task"]["Levels"] == {"fetch_tool": "Fetch-Tool", "table_assembly": "Table-Assembly"}


@pytest.mark.parametrize("table, part, pid, spoil", [("results.csv", "S02.csv", "S02", _edit),
                                                      ("trials.csv", "S01.trials.csv", "S01", _edit_trials)],
                         ids=["results", "trials"])
def test_tables_are_assembled_only_from_parts_that_match_their_markers(session, table, part, pid, spoil):
    (session / table).unlink()
    spoil(session / "parts" / part)
    with pytest.raises(UserError) as err:
        folder.assemble_results(load_protocol(SMOKE), session)
    path, done = session / "parts" / part, session / "parts" / f"{pid}.done"
    assert str(err.value) == (f"{path}: does not match the sha256 in {done} (missing, cut short or edited), so "
                              f"results.csv was not written; run the same command again to run {pid} again")
    assert not (session / table).exists()
