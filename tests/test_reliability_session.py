"""Whole sessions under faults and in occupied folders (docs/RELIABILITY.md, "Folders and faults"):
every path written resolves inside --out; --fresh removes only what an earlier session of the
study wrote; SIGINT and SIGTERM stop cleanly and the same command resumes to byte-identical
results; a full disk (ENOSPC, simulated) gives one sentence and leaves no partial file."""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from reliability_env import one_sentence

from study import outputs
from study.cli import main
from study.recording.verify import verify_recording

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "protocols" / "smoke.toml"
IDS = ("S01", "S02")

_WRITES: list[tuple[str, str]] | None = None  # (event, path) while a test audits


def _audit(event: str, args: tuple) -> None:
    if _WRITES is None:
        return
    if event == "open":
        path, mode, flags = args
        writing = (isinstance(mode, str) and any(c in mode for c in "wax+")) or (
            mode is None and isinstance(flags, int) and flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT))
        paths = [path] if writing else []
    elif event in ("os.rename", "os.remove", "os.rmdir", "os.mkdir", "os.truncate", "shutil.rmtree"):
        paths = list(args[:2]) if event == "os.rename" else [args[0]]
    else:
        return
    _WRITES.extend((event, str(p)) for p in paths if isinstance(p, str | os.PathLike))


sys.addaudithook(_audit)


def run_args(out: Path, ckpt: Path, *extra: str) -> list[str]:
    return ["run", str(SMOKE), "--out", str(out), "--models", str(ckpt), "--jobs", "1", "--no-report", *extra]


@pytest.fixture(scope="module")
def finished(ckpt, tmp_path_factory):
    """A finished smoke session, run in this process while every write is audited."""
    global _WRITES
    out = tmp_path_factory.mktemp("study") / "smoke"
    _WRITES = []
    try:
        assert main(["run", str(SMOKE), "--out", str(out), "--models", str(ckpt), "--jobs", "1"]) == 0
        writes = list(_WRITES)
    finally:
        _WRITES = None
    return out, writes


def test_every_path_written_resolves_inside_out(finished):
    out, writes = finished
    import matplotlib

    # Python's bytecode cache and matplotlib's own config/cache folders are the libraries', not ours
    caches = (matplotlib.get_configdir(), matplotlib.get_cachedir())
    ours = [(e, p) for e, p in writes if "__pycache__" not in p and not any(outputs.is_within(p, c) for c in caches)]
    assert any(p.endswith("results.csv") for _, p in ours) and any(".rrd" not in p for _, p in ours)
    outside = [(e, p) for e, p in ours if not outputs.is_within(p, out)]
    assert not outside, outside
    files = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    assert not [f for f in files if f.endswith(".tmp")]
    assert {"S01.rrd", "S02.rrd", "parts/S01.done", "results.csv", "session.json", "report.md"} <= set(files)


# ---- --fresh and occupied folders --------------------------------------------------------------
def test_fresh_refuses_a_folder_without_session_json_and_deletes_nothing(tmp_path, ckpt, capsys):
    f = tmp_path / "f"
    (f / "parts").mkdir(parents=True)
    (f / "holiday.rrd").write_text("x\n")
    (f / "results.csv").write_text("a\n")
    (f / "parts" / "notes.txt").write_text("k\n")
    before = {p: p.read_bytes() for p in f.rglob("*") if p.is_file()}
    for extra in (["--fresh"], []):
        assert main(run_args(f, ckpt, *extra)) == 2
        one_sentence(capsys.readouterr().err, str(f), "no session.json")
    assert {p: p.read_bytes() for p in f.rglob("*") if p.is_file()} == before


def test_fresh_refuses_another_studys_folder(finished, tmp_path, ckpt, capsys):
    out = tmp_path / "other"
    shutil.copytree(finished[0], out)
    m = json.loads((out / "session.json").read_text())
    (out / "session.json").write_text(json.dumps({**m, "study": "holiday"}))
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert main(run_args(out, ckpt, "--fresh")) == 2
    one_sentence(capsys.readouterr().err, "session.json", "'holiday'")
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


def test_fresh_removes_only_what_the_session_wrote(finished, tmp_path, ckpt):
    out = tmp_path / "again"
    shutil.copytree(finished[0], out)
    foreign = {out / "notes.txt": b"mine", out / "holiday.rrd": b"x", out / "parts" / "notes.txt": b"k",
               out / "figures" / "mine.png": b"png"}
    for p, b in foreign.items():
        p.parent.mkdir(exist_ok=True)
        p.write_bytes(b)
    (out / "parts" / "S01.csv").write_text("torn")  # an earlier session's part: replaced
    assert main(run_args(out, ckpt, "--fresh")) == 0
    assert all(p.read_bytes() == b for p, b in foreign.items())
    assert (out / "results.csv").read_bytes() == (finished[0] / "results.csv").read_bytes()


# ---- SIGINT / SIGTERM --------------------------------------------------------------------------
def _start(out: Path, ckpt: Path, jobs: int) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "study.cli", *run_args(out, ckpt)]
    cmd[cmd.index("--jobs") + 1] = str(jobs)
    # a test run started in the background of a script inherits an ignored SIGINT, and Python
    # then leaves Ctrl-C ignored in the child: give it the default, as at an interactive terminal
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, env={**os.environ, "MUJOCO_GL": "egl"},
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


@pytest.mark.parametrize("sig, jobs", [(signal.SIGINT, 1), (signal.SIGTERM, 1), (signal.SIGTERM, 2)])
def test_signal_stops_cleanly_and_rerun_is_byte_identical(finished, ckpt, tmp_path, capsys, sig, jobs):
    for attempt in range(3):
        # On a loaded machine the session can finish every participant between the poll and the
        # signal (it then exits 0 with nothing to stop): that is not a stop, so try again.
        out = tmp_path / f"stopped{attempt}"
        proc = _start(out, ckpt, jobs)
        deadline = time.monotonic() + 300
        while not any((out / "parts" / f"{i}.csv").exists() for i in IDS) and proc.poll() is None \
                and time.monotonic() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None, "the session ended before it could be stopped"
        # Ctrl-C reaches the whole foreground group; SIGTERM (e.g. `kill`) only the main process
        os.killpg(proc.pid, sig) if sig == signal.SIGINT else proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
        finished_all = all((out / "parts" / f"{i}.done").exists() for i in IDS)
        if not (proc.returncode == 0 and finished_all):
            break
    assert proc.returncode == 128 + sig, err
    msgs = [ln for ln in err.splitlines() if "leapt-study run:" in ln]
    assert "Traceback" not in err and len(msgs) == 1, err
    assert f"stopped by {sig.name}" in msgs[0] and "resume" in msgs[0], err
    left = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    assert not [f for f in left if f.endswith(".tmp")] and "results.csv" not in left, left
    for i in IDS:  # a recording is left only for a finished participant
        assert (f"{i}.rrd" in left) == (f"parts/{i}.done" in left), left
    time.sleep(0.5)  # let terminated workers go
    assert main(run_args(out, ckpt)) == 0
    assert (out / "results.csv").read_bytes() == (finished[0] / "results.csv").read_bytes()
    for i in IDS:
        verify_recording(out / f"{i}.rrd")


# ---- a full disk --------------------------------------------------------------------------------
class _FullDisk:
    """`open` for study.outputs whose files fail to write with ENOSPC when `match` is in the path."""

    def __init__(self, match: str) -> None:
        self.match = match

    def __call__(self, path, mode="r", *args, **kwargs):
        f = open(path, mode, *args, **kwargs)
        if self.match in str(path):
            def write(_data):
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            f.write = write
        return f


def test_full_disk_while_writing_results(finished, ckpt, tmp_path, capsys, monkeypatch):
    out = tmp_path / "full"
    monkeypatch.setattr(outputs, "open", _FullDisk("parts/S01.csv"), raising=False)
    assert main(run_args(out, ckpt)) == 2
    one_sentence(capsys.readouterr().err, str(out / "parts" / "S01.csv"), "disk is full", "rerun")
    left = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    assert left == ["session.json"], left  # no part, no temporary file, no partial recording
    monkeypatch.undo()
    assert main(run_args(out, ckpt)) == 0
    assert (out / "results.csv").read_bytes() == (finished[0] / "results.csv").read_bytes()


def test_full_disk_while_writing_a_recording(finished, ckpt, tmp_path, capsys, monkeypatch):
    from study.recording.writer import SessionRecording

    out = tmp_path / "full_rrd"
    calls = {"n": 0}
    log_step = SessionRecording.log_step

    def failing(self, *a, **kw):
        calls["n"] += 1
        if self.path.name == "S02.rrd" and calls["n"] > 20:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self.path))
        return log_step(self, *a, **kw)

    monkeypatch.setattr(SessionRecording, "log_step", failing)
    assert main(run_args(out, ckpt)) == 2
    one_sentence(capsys.readouterr().err, str(out / "S02.rrd"), "disk is full")
    assert (out / "parts" / "S01.done").exists() and (out / "S01.rrd").exists()
    assert not (out / "S02.rrd").exists() and not (out / "parts" / "S02.done").exists()
    assert not list(out.rglob("*.tmp"))
    monkeypatch.undo()
    assert main(run_args(out, ckpt)) == 0
    assert (out / "results.csv").read_bytes() == (finished[0] / "results.csv").read_bytes()


def test_corrupt_checkpoint_is_named_not_silently_replaced(ckpt, tmp_path, capsys):
    models = tmp_path / "models"
    shutil.copytree(ckpt, models)
    bad = models / "fetch_tool" / "leapt_gru.pt"
    bad.write_bytes(bad.read_bytes()[:100])
    before = bad.read_bytes()
    assert main(run_args(tmp_path / "out", models)) == 2
    one_sentence(capsys.readouterr().err, str(bad))
    assert bad.read_bytes() == before and not (tmp_path / "out").exists()
