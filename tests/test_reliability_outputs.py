"""Output paths and recordings folders given to `record`, `collect` and `report`: a wrong or
occupied target exits 2 with one sentence and changes nothing; no command overwrites a file it
did not create (docs/RELIABILITY.md, "Input kinds")."""

from __future__ import annotations

import pytest
from demo_results import write_demo_results
from reliability_env import refused

from study.cli import main


def record(out, *extra):
    return ["record", "--task", "fetch_tool", "--participant", "P13", "--out", str(out), *extra]


# (case, set-up in tmp_path returning argv, the file the message names, words)
def _rec_png(t):
    return record(t / "v.png"), "v.png", ".jsonl"


def _rec_csv(t):
    return record(t / "b.csv"), "b.csv", ".jsonl"


def _rec_existing_log(t):
    (t / "k.jsonl").write_text("mine\n")
    return record(t / "k.jsonl"), "k.jsonl", "--force"


def _rec_existing_results(t):
    (t / "k.csv").write_text("my table\n")
    return record(t / "k.jsonl"), "k.csv", "--force"


def _rec_existing_view(t):
    (t / "k.png").write_bytes(b"\x89PNG my picture")
    return record(t / "k.jsonl"), "k.png", "--force"


def _rec_out_folder(t):
    (t / "d.jsonl").mkdir()
    return record(t / "d.jsonl"), "d.jsonl", "is a folder"


def _rec_bad_id(t):
    return ["record", "--task", "fetch_tool", "--participant", "../x", "--out", str(t / "k.jsonl")], "'../x'", "id"


def _rec_episodes(t):
    return record(t / "k.jsonl", "--episodes", "1000000000"), "--episodes", "1..1000"


def _rec_seed(t):
    return record(t / "k.jsonl", "--seed", "-1"), "--seed", "0.."


def _collect_onto_file(t):
    (t / "f").write_text("x")
    return ["collect", "--task", "fetch_tool", "--episodes", "1", "--out", str(t / "f")], "f", "is a file"


def _collect_foreign_manifest(t):
    (t / "d").mkdir()
    (t / "d" / "manifest.json").write_text('{"my": "notes"}')
    return ["collect", "--task", "fetch_tool", "--episodes", "1", "--out", str(t / "d")], "manifest.json", "not a dataset"


def _collect_negative_seed(t):
    return ["collect", "--task", "fetch_tool", "--seed", "-3", "--out", str(t / "d")], "--seed", "0.."


def _demo(t):
    return write_demo_results(t / "rec", seed=1, n_participants=4, episodes=1, steps=3)


def _report_out_file(t):
    rec = _demo(t)
    (t / "r.txt").write_text("x")
    return ["report", str(rec), "--out", str(t / "r.txt")], "r.txt", "is a file"


def _report_session_latin1(t):
    rec = _demo(t)
    (rec / "session.json").write_bytes((rec / "session.json").read_bytes().replace(b'"demo"', b'"d\xe9mo"', 1))
    return ["report", str(rec)], "session.json", "UTF-8"


def _report_results_latin1(t):
    rec = _demo(t)
    (rec / "results.csv").write_bytes((rec / "results.csv").read_bytes().replace(b"demo", b"d\xe9mo", 1))
    return ["report", str(rec)], "results.csv", "UTF-8"


def _report_foreign_md(t):
    rec = _demo(t)
    (rec / "report.md").write_text("# My own notes\n")
    return ["report", str(rec)], "report.md", "not written by"


def _report_foreign_html(t):
    rec = _demo(t)
    (t / "o").mkdir()
    (t / "o" / "report.html").write_text("<html><title>Mine</title></html>")
    return ["report", str(rec), "--out", str(t / "o")], "report.html", "not written by"


def _report_foreign_figure(t):
    rec = _demo(t)
    (t / "o" / "figures").mkdir(parents=True)
    (t / "o" / "figures" / "fetch_tool_box.png").write_bytes(b"my figure")
    return ["report", str(rec), "--out", str(t / "o")], "fetch_tool_box.png", "not written by"


def _stats_then_report_dir(t):
    return ["report", str(t / "missing")], "missing", "not a folder"


CASES = [
    ("record --out v.png", _rec_png), ("record --out b.csv", _rec_csv),
    ("record onto a key log", _rec_existing_log), ("record onto its results file", _rec_existing_results),
    ("record onto its view file", _rec_existing_view), ("record --out a folder", _rec_out_folder),
    ("record a path as participant", _rec_bad_id), ("record a billion episodes", _rec_episodes),
    ("record a negative seed", _rec_seed),
    ("collect --out onto a file", _collect_onto_file), ("collect onto a foreign manifest", _collect_foreign_manifest),
    ("collect a negative seed", _collect_negative_seed),
    ("report --out onto a file", _report_out_file), ("report non-UTF-8 session.json", _report_session_latin1),
    ("report non-UTF-8 results.csv", _report_results_latin1), ("report over a foreign report.md", _report_foreign_md),
    ("report over a foreign report.html", _report_foreign_html), ("report over a foreign figure", _report_foreign_figure),
    ("report a missing folder", _stats_then_report_dir),
]


@pytest.mark.parametrize("case, make", CASES, ids=[c[0] for c in CASES])
def test_refused_and_nothing_changed(tmp_path, capsys, case, make):
    argv, named, words = make(tmp_path)
    refused(tmp_path, argv, capsys, named, words)


def test_report_rewrites_its_own_files_and_warns_about_missing_recordings(tmp_path, capsys):
    rec = _demo(tmp_path)
    (rec / "P02.rrd").unlink()
    (rec / "P01.rrd").write_bytes(b"a real recording would be here")
    assert main(["report", str(rec)]) == 0
    first = (rec / "report.md").read_text()
    assert main(["report", str(rec)]) == 0  # its own report.md, report.html and figures
    assert (rec / "report.md").read_text() == first
    err = capsys.readouterr().err
    assert "P02.rrd is missing" in err and "P03.rrd is empty" in err and "P01.rrd" not in err
    assert "Warning: recording" in first and "P02.rrd is missing" in first
    assert not list(rec.rglob("*.tmp"))
