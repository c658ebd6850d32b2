"""Where a study's participants run: the local process pool (the default, in study.session.runner) or a
Ray cluster (`leapt-study run PROTOCOL --executor ray [--address ADDR]`, docs/SCALE.md).

With Ray each participant is one Ray task (`num_cpus=1`, retried `MAX_RETRIES` times when its
worker or node is lost). Nothing needs a shared filesystem:

- the driver puts the validated protocol and the bytes of the model files it needs into the object
  store once (a worker runs that `Protocol` object, as a pool worker runs the one its
  `study.session.levels.Job` carries: no worker reads the protocol file); the first worker on a
  machine writes the files to a private per-user cache folder there (`models_cache()`, one folder
  per study digest), and each worker process loads them once and keeps them for the next
  participants it runs (study.session.loaded_models caches them per process);
- a task gets only small arguments: the participant's index, its key logs (bytes) and the rows an
  interrupted earlier run already wrote for it, which the worker must reproduce exactly;
- the worker runs the participant with the same code as the local pool
  (`study.session.levels.run_guarded`) in a temporary folder and returns the rows, the `.done` marker
  and the bytes of the verified recording; the driver writes them into `--out` with the same
  atomic writes as the local pool (recording, then rows, then the marker).

So a driver killed at any point (even SIGKILL) leaves finished participants complete, and the same
command resumes them exactly as the local pool does; the results are byte-identical to it.

Ray is optional (`pip install -e '.[cluster]'`) and imported only when this executor is used.
"""

from __future__ import annotations

import hashlib
import importlib.util
import ipaddress
import logging
import os
import shutil
import sys
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any, TypedDict

from tqdm import tqdm

from study import outputs
from study.errors import UserError
from study.session import levels
from study.session.loaded_models import model_paths
from study.session.protocol.load import Protocol

if TYPE_CHECKING:  # Ray is optional, imported only when this executor is used
    from ray import ObjectRef

EXECUTORS = ("local", "ray")
INSTALL_HINT = "pip install -e '.[cluster]'"
MAX_RETRIES = 3  #: Ray re-runs a participant whose worker process or node died this many times
#: Ray resolves "127.0.0.1" to the machine's network address (and then listens on every interface)
#: unless this is off; a local cluster must stay on loopback (docs/SCALE.md).
LOOPBACK_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"
#: Test hook: a path `<dir>/<participant id>.crashed`; the first task of that participant creates
#: the file and kills its worker process (a lost worker that Ray must retry).
FAIL_ONCE_ENV = "LEAPT_RAY_FAIL_ONCE"
#: Environment variables the driver passes on to the workers (rendering backend and the hook).
WORKER_ENV = ("MUJOCO_GL", "PYOPENGL_PLATFORM", FAIL_ONCE_ENV)


def ray_installed() -> bool:
    """Whether Ray can be imported (without importing it)."""
    try:
        return importlib.util.find_spec("ray") is not None
    except (ImportError, ValueError):
        return False


def require_ray() -> None:
    """A one-sentence UserError (exit 2) when `--executor ray` is asked and Ray is missing."""
    if not ray_installed():
        raise UserError(f"--executor ray needs Ray, which is not installed; install it with "
                        f"`{INSTALL_HINT}` (or leave out --executor to use the local process pool)")


def is_loopback(address: str | None) -> bool:
    """Whether a Ray address (`host:port`, `ray://host:port` or None for a new local cluster)
    names this machine's loopback interface."""
    if address is None:
        return True
    host = address.split("://", 1)[-1].rsplit(":", 1)[0].strip("[]")
    if host in ("localhost", "auto"):  # "auto": a cluster started on this machine
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


# ---- what the workers need ---------------------------------------------------------------------
def model_files(checkpoints: Path, protocol: Protocol) -> dict[str, bytes]:
    """The bytes of every model file the protocol's participants load from `checkpoints`, keyed
    by path relative to it (study.session.loaded_models.model_paths)."""

    root = Path(checkpoints)
    rels = model_paths(protocol, root)
    files = {}
    for rel in rels:
        try:
            files[rel] = (root / rel).read_bytes()
        except OSError as err:
            raise UserError(f"{root / rel}: cannot be read to send it to the Ray workers ({err.strerror}); "
                            "check --models") from None
    return files


def bundle_digest(protocol: Protocol, files: dict[str, bytes]) -> str:
    """Identifies the protocol and model files a worker caches (one study's shared state)."""
    h = hashlib.sha256(protocol.sha256.encode())
    for rel in sorted(files):
        h.update(rel.encode() + b"\0" + hashlib.sha256(files[rel]).digest())
    return h.hexdigest()


@dataclass
class RayJob:
    """One participant's task arguments (small; the protocol and models travel by object ref)."""

    index: int
    participant: str
    seed: int | None  # overrides the protocol's study.seed (model sampling seeds)
    stream: str | None  # gRPC URL of a Rerun viewer the worker streams to, besides the .rrd bytes
    keylogs: dict[str, bytes]  # task -> key-log bytes (keylog participants)
    stored_part: bytes | None  # rows an interrupted earlier run wrote (parts/<id>.csv), to reproduce
    bf16: bool | None = None  # bf16 autocast in the live beliefs, as the driver decided (session.json)
    stored_trials: bytes | None = None  # its exchanges so far (parts/<id>.trials.csv), kept with the rows


class WorkerResult(TypedDict):
    """What a Ray worker returns for one participant: its summary and the bytes of its files."""

    summary: dict
    part: bytes  # parts/<id>.csv
    trials: bytes  # parts/<id>.trials.csv
    done: bytes  # parts/<id>.done
    recording: bytes | None  # <id>.rrd; None: the protocol records nothing (record = "none")
    recording_sha256: str | None


class Shared(TypedDict):
    """The study's state every Ray worker fetches once from the object store."""

    protocol: Protocol
    models: dict[str, bytes]  # model file bytes by path relative to the models folder


# ---- the worker side ---------------------------------------------------------------------------
_SHARED: dict[str, tuple[Protocol, Path]] = {}  # per worker process: digest -> (protocol, models dir)


def models_cache() -> Path:
    """This machine's folder of model copies for Ray workers (per user, private): one folder per
    study digest, written once per machine and reused by every worker process and later runs."""
    root = Path(tempfile.gettempdir()) / f"leapt-ray-models-{os.getuid()}"
    root.mkdir(mode=0o700, exist_ok=True)
    return root


def _shared(digest: str, ref: list[ObjectRef[Shared]]) -> tuple[Protocol, Path]:
    """The study's protocol and a local copy of its model files, fetched from the object store
    once per worker process (`ref` is a one-element list so that Ray does not fetch the object
    for every task); the files are written once per machine, atomically (a folder renamed into
    place), so a worker killed while writing leaves no partial copy."""
    if digest not in _SHARED:
        import ray

        shared: Shared = ray.get(ref[0])
        final = models_cache() / digest
        if not final.is_dir():
            tmp = Path(tempfile.mkdtemp(prefix=f".{digest[:12]}-", dir=final.parent))
            try:
                for rel, data in shared["models"].items():
                    (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
                    (tmp / rel).write_bytes(data)
                os.rename(tmp, final)
            except OSError:
                if not final.is_dir():  # another worker did not win the race either: a real error
                    raise
            finally:
                shutil.rmtree(tmp, ignore_errors=True)
        _SHARED[digest] = (shared["protocol"], final)
    return _SHARED[digest]


def _maybe_fail_once(participant: str) -> None:
    """The FAIL_ONCE_ENV test hook: kill this worker process on a participant's first attempt."""
    marker = os.environ.get(FAIL_ONCE_ENV)
    if marker and Path(marker).stem == participant and not Path(marker).exists():
        Path(marker).write_text("crashed once\n", encoding="utf-8")
        os._exit(1)


def ray_participant(job: RayJob, ref: list[ObjectRef[Shared]], digest: str) -> WorkerResult:
    """Run one participant on a Ray worker, in a temporary folder; returns its summary, the bytes
    of its rows (`parts/<id>.csv`), of its `.done` marker and of its verified recording."""

    _maybe_fail_once(job.participant)
    protocol, models = _shared(digest, ref)
    spec = protocol.participants[job.index]
    with tempfile.TemporaryDirectory(prefix=f"leapt-{job.participant}-") as tmp:
        work = Path(tmp)
        if spec.kind == "keylog":
            logs = {}
            for task, data in job.keylogs.items():
                logs[task] = work / "keylogs" / f"{task}.jsonl"
                logs[task].parent.mkdir(parents=True, exist_ok=True)
                logs[task].write_bytes(data)
            people = list(protocol.participants)
            people[job.index] = replace(spec, keylogs=logs)
            protocol = replace(protocol, participants=tuple(people))
        out = work / "out"
        (out / "parts").mkdir(parents=True)
        if job.stored_part is not None:
            (out / "parts" / f"{spec.id}.csv").write_bytes(job.stored_part)
        if job.stored_trials is not None:
            (out / "parts" / f"{spec.id}.trials.csv").write_bytes(job.stored_trials)
        summary = levels.run_guarded(levels.Job(protocol, str(out), job.index, str(models), job.seed, job.stream,
                                                job.bf16))
        rrd = out / f"{spec.id}.rrd"
        recording = rrd.read_bytes() if protocol.record != "none" else None
        return {"summary": summary, "part": (out / "parts" / f"{spec.id}.csv").read_bytes(),
                "trials": (out / "parts" / f"{spec.id}.trials.csv").read_bytes(),
                "done": (out / "parts" / f"{spec.id}.done").read_bytes(), "recording": recording,
                "recording_sha256": None if recording is None else hashlib.sha256(recording).hexdigest()}


# ---- the driver side ---------------------------------------------------------------------------
def import_ray(address: str | None) -> ModuleType:
    """Import Ray; for a cluster on this machine's loopback, first keep Ray from replacing
    127.0.0.1 by the machine's network address."""
    require_ray()
    if is_loopback(address):
        os.environ.setdefault(LOOPBACK_ENV, "0")
    import ray

    if is_loopback(address) and os.environ.get(LOOPBACK_ENV) == "0":
        from ray._private import ray_constants

        ray_constants.ENABLE_RAY_CLUSTER = False  # in case Ray was imported before the line above
    return ray


def driver_address(address: str | None) -> str:
    """The address the driver binds: always 127.0.0.1, so it joins only a local cluster or one on
    this machine's loopback; a cluster on another machine stops here with one sentence."""
    if not is_loopback(address):
        raise UserError(f"--address {address} is a cluster on another machine, and this harness binds Ray only to "
                        "127.0.0.1; start a cluster here (`ray start --head --node-ip-address=127.0.0.1`) and pass "
                        "--address auto, or leave --address out for a local one (docs/SCALE.md)")
    return "127.0.0.1"


def connect(ray: ModuleType, address: str | None, cpus: int) -> bool:
    """Start a local loopback cluster of `cpus` CPUs (address None) or connect to the one at
    `address`; returns whether this call did (and so must shut it down). Already connected: no-op."""
    if ray.is_initialized():
        return False
    env = {k: os.environ[k] for k in WORKER_ENV if k in os.environ}
    env.setdefault("MUJOCO_GL", "egl")
    common: dict[str, Any] = {"logging_level": logging.WARNING, "runtime_env": {"env_vars": env}}
    driver_address(address)  # a cluster elsewhere stops here, before Ray starts anything
    try:
        if address is None:
            # "local": always a new cluster, never one that `ray start` left on this machine
            ray.init(address="local", _node_ip_address="127.0.0.1", include_dashboard=False, num_cpus=cpus, **common)
        else:
            ray.init(address=address, _node_ip_address="127.0.0.1", **common)
    except (ConnectionError, RuntimeError, ValueError) as err:
        where = "a local Ray cluster" if address is None else f"the Ray cluster at --address {address}"
        raise UserError(f"cannot start or reach {where} ({str(err).splitlines()[0] if str(err) else type(err).__name__}); "
                        "check the address and that `ray status` works there (docs/SCALE.md)") from None
    if address is None:
        bound = ray.get_runtime_context().gcs_address.rsplit(":", 1)[0]
        if not is_loopback(bound):
            ray.shutdown()
            raise UserError(f"the local Ray cluster bound to {bound}, not to loopback; set {LOOPBACK_ENV}=0 "
                            "in the environment before running (docs/SCALE.md)")
    return True


def _result(ray: ModuleType, ref: ObjectRef[WorkerResult], participant: str) -> WorkerResult:
    """A task's result; a participant's UserError stays one sentence, a lost worker beyond its
    retries becomes one."""
    from ray import exceptions as rex

    try:
        return ray.get(ref)
    except rex.RayTaskError as err:
        cause = getattr(err, "cause", None)
        if isinstance(cause, UserError):
            raise UserError(str(cause)) from None
        if isinstance(cause, BaseException):
            raise cause from None
        raise
    except (rex.WorkerCrashedError, rex.NodeDiedError, rex.OwnerDiedError, rex.ObjectLostError) as err:
        raise UserError(f"participant {participant} was lost {MAX_RETRIES + 1} times on the Ray cluster "
                        f"({type(err).__name__}); finished participants are kept; run the same command "
                        "again to resume") from None


def write_participant(out: Path, participant: str, result: WorkerResult) -> None:
    """Write what a worker returned with the session's atomic writes: the recording, the rows,
    then the `.done` marker (a kill in between leaves the participant unfinished, to be rerun)."""
    rrd, part, done = out / f"{participant}.rrd", out / "parts" / f"{participant}.csv", out / "parts" / f"{participant}.done"
    trials = out / "parts" / f"{participant}.trials.csv"
    if not all(outputs.is_within(p, out) for p in (rrd, part, trials, done)):
        raise UserError(f"participant id {participant!r} would write outside {out}; fix the id")
    recording = result["recording"]  # None: the protocol records nothing (record = "none")
    if recording is not None and hashlib.sha256(recording).hexdigest() != result["recording_sha256"]:
        raise UserError(f"{rrd}: the recording of {participant} arrived damaged from its Ray worker; "
                        "run the same command again to resume")
    (out / "parts").mkdir(parents=True, exist_ok=True)
    if recording is not None:
        outputs.atomic_write(rrd, recording)
    outputs.atomic_write(part, result["part"])
    outputs.atomic_write(trials, result["trials"])
    outputs.atomic_write(done, result["done"])


def run_on_ray(protocol: Protocol, out: Path, jobs: int, todo: list[levels.Job], checkpoints: str,
               address: str | None, bar: tqdm) -> list[dict]:
    """Run the participants of `todo` (the session's unfinished `study.session.levels.Job`s, chosen by
    the parent) as Ray tasks; write each one's files as it finishes and count it on `bar`.
    Returns their summaries."""
    ray = import_ray(address)
    started = connect(ray, address, jobs)
    pending: dict[ObjectRef[WorkerResult], str] = {}
    summaries: list[dict] = []
    try:
        files = model_files(Path(checkpoints), protocol)
        digest = bundle_digest(protocol, files)
        shared = ray.put(Shared(protocol=protocol, models=files))
        task = ray.remote(num_cpus=1, max_retries=MAX_RETRIES)(ray_participant)
        for job in todo:
            spec = protocol.participants[job.index]
            part, trials = out / "parts" / f"{spec.id}.csv", out / "parts" / f"{spec.id}.trials.csv"
            rjob = RayJob(job.index, spec.id, job.seed, job.stream, {t: Path(p).read_bytes() for t, p in spec.keylogs.items()},
                          part.read_bytes() if part.exists() else None, job.bf16,
                          trials.read_bytes() if trials.exists() else None)
            pending[task.remote(rjob, [shared], digest)] = spec.id
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                participant = pending.pop(ref)
                result = _result(ray, ref, participant)
                write_participant(out, participant, result)
                summaries.append(result["summary"])
                bar.update(1)
    finally:
        for ref in pending:  # a stop or an error: the other participants are not waited for
            try:
                ray.cancel(ref, force=True)
            except Exception:  # noqa: BLE001 - already finished or gone
                pass
        if started:
            ray.shutdown()
        sys.stdout.flush()
    return summaries
