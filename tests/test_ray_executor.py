"""`leapt-study run --executor ray` (docs/SCALE.md): the smoke protocol on a Ray cluster bound to
loopback gives a results.csv byte-identical to the local pool and recordings that verify; a worker
lost mid-participant is retried; a SIGKILLed driver resumes to identical results; without Ray the
flag is one sentence and exit 2.

One `ray start --head` cluster (2 CPUs, 127.0.0.1 only) serves the module; one more run lets the
driver start its own local cluster (the default without --address)."""

from __future__ import annotations

import ipaddress
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from study.cli import main
from study.errors import UserError
from study.recording.verify import verify_recording
from study.session.executors import driver_address, ray_installed

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "protocols" / "smoke.toml"
IDS = ("S01", "S02")


@pytest.fixture(scope="module")
def local(ckpt, tmp_path_factory):
    """The smoke study with the default local executor: the reference results."""
    out = tmp_path_factory.mktemp("local") / "smoke"
    assert main(["run", str(SMOKE), "--out", str(out), "--models", str(ckpt), "--jobs", "1", "--no-report"]) == 0
    return out


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _descendants(root: int) -> list[int]:
    children: dict[int, list[int]] = {}
    for name in os.listdir("/proc"):
        if name.isdigit():
            try:
                stat = Path(f"/proc/{name}/stat").read_text()
            except OSError:
                continue
            children.setdefault(int(stat.rsplit(")", 1)[1].split()[1]), []).append(int(name))
    out, todo = [], [root]
    while todo:
        pid = todo.pop()
        out.append(pid)
        todo += children.get(pid, [])
    return out


def _hex_ip(text: str) -> ipaddress.IPv4Address | ipaddress.IPv6Address:
    """An address of /proc/net/tcp{,6}: 32-bit words in host (little-endian) order."""
    raw = b"".join(bytes.fromhex(text[i:i + 8])[::-1] for i in range(0, len(text), 8))
    ip = ipaddress.ip_address(raw)
    return ip.ipv4_mapped or ip if isinstance(ip, ipaddress.IPv6Address) else ip


def listening_addresses(root: int) -> set[str]:
    """Every TCP address that `root` and its descendant processes listen on."""
    inodes = set()
    for pid in _descendants(root):
        try:
            fds = os.listdir(f"/proc/{pid}/fd")
        except OSError:
            continue
        for fd in fds:
            try:
                link = os.readlink(f"/proc/{pid}/fd/{fd}")
            except OSError:
                continue
            if link.startswith("socket:["):
                inodes.add(link[8:-1])
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            cols = line.split()
            if cols[3] == "0A" and cols[9] in inodes:  # LISTEN
                host, port = cols[1].split(":")
                found.add(f"{_hex_ip(host)}:{int(port, 16)}")
    return found


@pytest.fixture(scope="module", autouse=True)
def ray_env():
    """Ray reads its auth settings once per process: the same token and loopback setting for
    every cluster and driver of this module (the environment is restored afterwards)."""
    env = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_AUTH_MODE": "token",
           "RAY_AUTH_TOKEN": os.urandom(16).hex(), "RAY_USAGE_STATS_ENABLED": "0"}
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    yield env
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


def _no_ray() -> None:
    """Without Ray: skip on a developer's machine, fail in CI (which installs the cluster extra)."""
    reason = "Ray is not installed (pip install -e '.[cluster]')"
    if os.environ.get("CI"):
        pytest.fail(f"{reason}, yet CI installs it: the Ray tests would be skipped silently")
    pytest.skip(reason)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory, ray_env):
    """`ray start --head` on 127.0.0.1 with 2 CPUs and token auth; yields (address, env, pid).
    The token is ray_env's, set before Ray is first imported in this process."""
    if not ray_installed():
        _no_ray()
    port = _free_port()
    env = {**os.environ, **ray_env, "MUJOCO_GL": "egl"}
    log = tmp_path_factory.mktemp("ray") / "ray_start.log"
    ray_bin = Path(sys.executable).with_name("ray")
    with open(log, "wb") as f:
        head = subprocess.Popen([str(ray_bin), "start", "--head", "--node-ip-address=127.0.0.1", f"--port={port}",
                                 "--include-dashboard=false", "--num-cpus=2", "--disable-usage-stats", "--block"],
                                env=env, stdout=f, stderr=subprocess.STDOUT, start_new_session=True)
    address = f"127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 90
        while True:
            up = subprocess.run([str(ray_bin), "status", f"--address={address}"], env=env, capture_output=True, timeout=60)
            if up.returncode == 0:
                break
            assert head.poll() is None and time.monotonic() < deadline, log.read_text()[-2000:]
            time.sleep(1)
        yield address, env, head.pid
    finally:
        pids = _descendants(head.pid)
        os.killpg(head.pid, signal.SIGKILL)
        for pid in pids:  # workers live in process groups of their own
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        head.wait()


def _same_as_local(out: Path, local: Path) -> None:
    assert (out / "results.csv").read_bytes() == (local / "results.csv").read_bytes()
    for pid in IDS:
        assert (local / "parts" / f"{pid}.csv").read_bytes() == (out / "parts" / f"{pid}.csv").read_bytes()
        verify_recording(out / f"{pid}.rrd")
    assert not list(out.rglob("*.tmp"))


def test_cluster_listens_on_loopback_only(cluster):
    address, _, pid = cluster
    found = listening_addresses(pid)
    assert f"{address}" in found, found  # the GCS, on the address given
    assert all(ipaddress.ip_address(a.rsplit(":", 1)[0]).is_loopback for a in found), found


def test_ray_executor_on_a_cluster_gives_the_local_results(cluster, ckpt, local, tmp_path):
    address, _, pid = cluster
    out = tmp_path / "ray"
    assert main(["run", str(SMOKE), "--out", str(out), "--models", str(ckpt), "--no-report",
                 "--executor", "ray", "--address", address]) == 0
    _same_as_local(out, local)
    # the workers that ran the participants listened on loopback only, too
    assert all(ipaddress.ip_address(a.rsplit(":", 1)[0]).is_loopback for a in listening_addresses(pid))


def test_ray_executor_with_record_none_returns_rows_and_no_recording(cluster, ckpt, local, tmp_path):
    address, _, _ = cluster
    protocol = tmp_path / "smoke.toml"
    protocol.write_text(SMOKE.read_text().replace('model_preset = "pilot"', 'model_preset = "pilot"\nrecord = "none"'))
    out = tmp_path / "ray"
    assert main(["run", str(protocol), "--out", str(out), "--models", str(ckpt), "--no-report",
                 "--executor", "ray", "--address", address]) == 0
    assert (out / "results.csv").read_bytes() == (local / "results.csv").read_bytes()
    assert not list(out.glob("*.rrd")) and len(list((out / "parts").glob("*.done"))) == 2


def test_own_local_cluster_and_a_lost_worker_is_retried(ckpt, local, tmp_path, monkeypatch):
    if not ray_installed():
        _no_ray()
    import ray

    marker = tmp_path / "S02.crashed"
    monkeypatch.setenv("LEAPT_RAY_FAIL_ONCE", str(marker))  # S02's first worker dies
    out = tmp_path / "ray_local"
    assert not ray.is_initialized()
    assert main(["run", str(SMOKE), "--out", str(out), "--models", str(ckpt), "--no-report",
                 "--executor", "ray", "--jobs", "2"]) == 0
    assert marker.exists(), "the injected worker failure did not happen"
    assert not ray.is_initialized()  # the cluster the run started is gone again
    _same_as_local(out, local)


def test_sigkill_of_the_driver_then_rerun_resumes_to_identical_results(cluster, ckpt, local, tmp_path):
    address, env, _ = cluster
    out = tmp_path / "killed"
    args = ["run", str(SMOKE), "--out", str(out), "--models", str(ckpt), "--no-report",
            "--executor", "ray", "--address", address]
    proc = subprocess.Popen([sys.executable, "-m", "study.cli", *args], cwd=ROOT, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 300
    while not list((out / "parts").glob("*.done")) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, "the session ended before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (out / "results.csv").exists()
    assert list((out / "parts").glob("*.done")), "killed before any participant finished"
    rerun = subprocess.run([sys.executable, "-m", "study.cli", *args], cwd=ROOT, env=env, capture_output=True, text=True)
    assert rerun.returncode == 0, rerun.stderr[-2000:]
    _same_as_local(out, local)


def test_without_ray_the_flag_is_one_sentence_and_exit_2(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed
    out = tmp_path / "never"
    assert main(["run", str(SMOKE), "--out", str(out), "--executor", "ray"]) == 2
    err = capsys.readouterr().err
    assert "pip install -e '.[cluster]'" in err and err.strip().count("\n") == 0
    assert not out.exists()
    assert main(["run", str(SMOKE), "--out", str(out), "--address", "127.0.0.1:6379"]) == 2
    assert "--executor ray" in capsys.readouterr().err


def test_worker_gets_only_the_model_files_it_needs(ckpt, local, tmp_path):
    """No shared filesystem: what a worker is sent is enough to load every model (a copy of just
    those files is a complete models folder), and none of the driver's paths are needed."""
    from study.session.executors import model_files
    from study.session.loaded_models import check_models
    from study.session.protocol.load import load_protocol

    files = model_files(ckpt, load_protocol(SMOKE))
    copy = tmp_path / "models"
    for rel, data in files.items():
        (copy / rel).parent.mkdir(parents=True, exist_ok=True)
        (copy / rel).write_bytes(data)
    assert check_models(load_protocol(SMOKE), copy) == check_models(load_protocol(SMOKE), ckpt)
    shutil.rmtree(copy)


def test_a_driver_binds_only_loopback(monkeypatch):
    """Local or loopback clusters: the driver binds 127.0.0.1. A cluster elsewhere: one sentence
    before Ray starts, whatever the environment says (no Ray needed)."""
    for address in (None, "127.0.0.1:6379", "localhost:6379", "auto", "ray://[::1]:10001"):
        assert driver_address(address) == "127.0.0.1", address
    for address in ("10.1.2.3:6379", "ray://head.example:10001"):
        with pytest.raises(UserError, match="binds Ray only to 127.0.0.1"):
            driver_address(address)
    monkeypatch.setenv("LEAPT_RAY_NODE_IP", "10.1.2.4")  # the old escape hatch binds nothing now
    with pytest.raises(UserError, match="--address auto"):
        driver_address("10.1.2.3:6379")
