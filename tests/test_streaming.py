"""Watching a session live, headless: a Rerun gRPC server on 127.0.0.1 (the rerun CLI with
`--save`, no window) receives the session streamed by `leapt-study run --connect` (and by
`--viewer`, whose viewer is swapped for that server), and what it received is checked against the
`.rrd` files, which are written either way. Also `leapt-study view`."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from study.cli import main
from study.recording import verify, viewer
from study.recording.writer import recording_id

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "protocols" / "smoke.toml"
TASK = "fetch_tool"


@pytest.fixture(scope="module")
def models(exported):
    """Tiny models in the shipped format (so the session also runs on an exported folder)."""
    return exported["models"]


def _protocol(tmp_path: Path, participants: int = 2) -> Path:
    text = SMOKE.read_text().replace('tasks = ["fetch_tool", "table_assembly"]', f'tasks = ["{TASK}"]')
    if participants == 1:
        text = text[: text.index('[[participants]]\nid = "S02"')]
    path = tmp_path / "live.toml"
    path.write_text(text)
    return path


def _listeners(port: int) -> list[str]:
    """Local addresses (hex, as in /proc/net/tcp*) listening on `port`."""
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            addr, hex_port = local.split(":")
            if state == "0A" and int(hex_port, 16) == port:
                found.append(addr)
    return found


def _stop(proc) -> None:
    """Stop the server and its viewer binary, and check that nothing of it is left running."""
    viewer.stop_viewer(proc)
    with pytest.raises(ProcessLookupError):
        os.killpg(proc.pid, 0)


def _check_received(received: Path, out: Path, participants: list[str]) -> None:
    stores = verify.read_stores(received)
    for pid in participants:
        rid = recording_id("smoke", pid)
        assert rid in stores, f"the server received no recording of {pid}: {sorted(stores)}"
        local = verify.read_rows(out / f"{pid}.rrd")
        got = stores[rid]
        # every entity of the file arrived, with the same rows (images, beliefs, KL, dialogue ...)
        assert set(local) == set(got), sorted(set(local) ^ set(got))
        differ = [e for e in local if local[e] != got[e]]
        assert not differ, differ[:5]
        assert len(got[f"/{TASK}/methods/leapt_gru/human_belief"]) == 5  # T = 5 steps
    assert verify.blueprint_count(received) >= 1  # the default blueprint went to the viewer too


def test_connect_streams_the_whole_session_to_a_loopback_server(models, tmp_path):
    received = tmp_path / "received.rrd"
    url, proc = viewer.spawn_viewer(save=received)
    try:
        port = int(url.rsplit(":", 1)[1].split("/")[0])
        listening = _listeners(port)
        assert listening and all(a == "0100007F" for a in listening), f"not bound to 127.0.0.1 only: {listening}"
        out = tmp_path / "study"
        assert main(["run", str(_protocol(tmp_path)), "--out", str(out), "--models", str(models), "--jobs", "1",
                     "--no-report", "--connect", url]) == 0
    finally:
        _stop(proc)
    for pid in ("S01", "S02"):
        verify.verify_recording(out / f"{pid}.rrd")  # the files are complete as without streaming
        assert verify.blueprint_count(out / f"{pid}.rrd") >= 1
    _check_received(received, out, ["S01", "S02"])


def test_viewer_flag_spawns_a_viewer_and_streams_to_it(models, tmp_path, monkeypatch, capsys):
    received, spawned = tmp_path / "viewer.rrd", []
    real = viewer.spawn_viewer

    def headless_viewer(port=None, **kwargs):  # the same spawn path, a window-less server instead of a window
        url, proc = real(port, save=received)
        spawned.append(proc)
        return url, proc

    monkeypatch.setattr(viewer, "spawn_viewer", headless_viewer)
    out = tmp_path / "study"
    try:
        assert main(["run", str(_protocol(tmp_path, participants=1)), "--out", str(out), "--models", str(models),
                     "--jobs", "1", "--no-report", "--viewer"]) == 0
    finally:
        for proc in spawned:
            _stop(proc)
    assert len(spawned) == 1
    printed = capsys.readouterr().out
    assert "streaming live to the Rerun viewer at rerun+http://127.0.0.1:" in printed
    assert f"leapt-study view {out}" in printed
    _check_received(received, out, ["S01"])


def test_viewer_command_binds_to_loopback():
    for cmd in (viewer.viewer_command(9000), viewer.viewer_command(9000, save="x.rrd")):
        assert cmd[cmd.index("--bind") + 1] == "127.0.0.1"


@pytest.mark.parametrize("value", ["http://127.0.0.1:9876/proxy", "rerun+http://127.0.0.1/proxy", "localhost:abc",
                                   "rerun+http://127.0.0.1:9876/other"])
def test_bad_connect_address_exits_2(value, tmp_path, capsys):
    assert main(["run", str(_protocol(tmp_path)), "--out", str(tmp_path / "never"), "--connect", value]) == 2
    err = capsys.readouterr().err
    assert "--connect" in err and "rerun+http://127.0.0.1:9876/proxy" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "never").exists()


def test_connect_with_no_viewer_listening_exits_2(tmp_path, capsys):
    port = viewer.free_port()
    assert main(["run", str(_protocol(tmp_path)), "--out", str(tmp_path / "never"), "--connect", str(port)]) == 2
    assert "no Rerun viewer listens" in capsys.readouterr().err
    assert viewer.grpc_url(str(port)) == f"rerun+http://127.0.0.1:{port}/proxy"


def test_view_opens_every_recording_with_the_default_blueprint(tmp_path, capsys):
    from recording_env import write_session  # tests/ is on sys.path

    folder = tmp_path / "study"
    folder.mkdir()
    write_session(folder / "P01.rrd")
    write_session(folder / "P02.rrd")
    (folder / "session.json").write_text(json.dumps({"methods": ["leapt_gru", "baseline_d"], "tasks": [TASK]}))
    assert main(["view", str(folder), "--print"]) == 0
    cmd = capsys.readouterr().out.strip().split()
    assert cmd[cmd.index("--bind") + 1] == "127.0.0.1"
    assert str(folder / "P01.rrd") in cmd and str(folder / "P02.rrd") in cmd and str(folder / "blueprint.rbl") in cmd
    assert verify.blueprint_count(folder / "blueprint.rbl") == 1


def test_view_of_a_folder_without_recordings_exits_2(tmp_path, capsys):
    assert main(["view", str(tmp_path)]) == 2
    assert str(tmp_path) in capsys.readouterr().err
    assert main(["view", str(tmp_path / "missing")]) == 2
