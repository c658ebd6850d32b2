"""Study sessions: per participant an independent job, protocol + participant + seed -> one .rrd
and that participant's rows of the results table.

At every step the robot policy asks, the participant answers, MuJoCo steps, and all methods update
their beliefs from the same stream (steps 1..t only). The measures are KL divergences between the
evaluation classifier's histogram over each method's samples and the Bayes-rational distribution
set by what the participant actually communicated (the paper's human-study measure).

Crash safety: a participant's rows are written atomically per finished episode to
`parts/<id>.csv`; `parts/<id>.done` marks a participant whose recording closed and verified. A
rerun skips finished participants and re-runs an interrupted one from its start (the recording
is rebuilt; rows already written are kept and must be reproduced exactly, else it stops).
"""

from __future__ import annotations

import csv
import io
import json
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import closing, contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from leapt.nets import native_bf16
from participants.base import Participant
from participants.keylog import KeyLogError, read_keylog
from participants.replay import ReplayParticipant
from participants.scripted import ScriptedParams, ScriptedParticipant
from study import outputs
from study.errors import Stopped, UserError
from study.session.dialogue import DIALOGUE_FIELDS, dialogue_steps, exchange_columns
from study.session.protocol import ParticipantSpec, Protocol, id_problem, load_protocol, study_tasks

RESULT_FIELDS = ("study", "participant", "task", "method", "episode", "step", "measure", "value")
MEASURES = ("robot_belief_kl", "human_belief_kl", "human_belief_consistent")
STEP_SECONDS = 1.0  # simulated time the robot takes per step, on top of the participant's answer


# ---- participants ------------------------------------------------------------------------------
def make_participant(protocol: Protocol, spec: ParticipantSpec, task: str) -> Participant:
    """The participant object of `spec` for one task."""
    if spec.kind == "scripted":
        params = ScriptedParams(seed=spec.seed, **spec.params) if spec.params else ScriptedParams.individual(spec.seed)
        return ScriptedParticipant(spec.id, params)
    try:
        return ReplayParticipant(spec.keylogs[task], task=task, protocol_checksum=protocol.sha256)
    except KeyLogError as err:
        raise UserError(str(err)) from None


def check_keylogs(protocol: Protocol) -> None:
    """Every key log reads, is for its task and protocol, and has the protocol's episode seeds."""
    for spec in protocol.participants:
        for task, path in spec.keylogs.items():
            try:
                log = read_keylog(path)
            except KeyLogError as err:
                raise UserError(str(err)) from None
            h = log.header
            problems = []
            if h.task != task:
                problems.append(f"it was recorded for task {h.task!r}")
            if h.protocol_checksum != protocol.sha256:
                problems.append("it was recorded under another version of the protocol (checksum differs)")
            if h.participant != spec.id:
                problems.append(f"it belongs to participant {h.participant!r}")
            wanted, recorded = protocol.episode_seeds(spec), list(h.seeds.get("episodes", []))
            if recorded[: len(wanted)] != wanted:  # a log may hold more episodes than the protocol runs
                problems.append(f"its episode seeds {recorded} do not start with the protocol's {wanted}")
            if problems:
                raise UserError(f"{path}: key log of {spec.id} for {task} does not fit {protocol.path}: "
                                f"{'; '.join(problems)}; re-record it or fix the protocol")


def dry_replay(protocol: Protocol) -> None:
    """Replay every key log against its task and the robot policy, without models, before any
    work: an unknown key, a key/symbol mismatch, a wrong query, a missing step, a header-only log
    or answers the session never asks for (`assert_consumed`) are refused up front."""
    from study.tasks import make_task
    from study.tasks.robot import make_policy

    logs = [(spec, t) for spec in protocol.participants if spec.kind == "keylog" for t in protocol.tasks]
    tasks: dict[str, object] = {}
    try:
        for spec, name in logs:
            if name not in tasks:
                tasks[name] = make_task(name)
            task = tasks[name]
            try:
                replay = ReplayParticipant(spec.keylogs[name], task=name, protocol_checksum=protocol.sha256)
                policy = make_policy(task, **protocol.robot.get(name, {}))
                for episode, seed in enumerate(protocol.episode_seeds(spec)):
                    for _ in dialogue_steps(task, policy, replay, episode, seed):
                        pass
                replay.assert_consumed(protocol.episodes_per_task)
            except KeyLogError as err:
                raise UserError(f"{err} (found by a dry replay of {spec.id}'s {name} log under "
                                f"{protocol.path}); re-record it with `leapt-study record` or fix "
                                "the protocol") from None
    finally:
        for task in tasks.values():
            task.close()  # type: ignore[attr-defined]


# ---- results files -----------------------------------------------------------------------------
def rows_to_csv(rows: list[dict], header: bool, fields: tuple[str, ...] = RESULT_FIELDS) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    if header:
        w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def atomic_write(path: Path, text: str) -> None:
    """Write `text` to `path` so that a kill leaves either the old or the new file, never half;
    a full disk is a one-sentence UserError and leaves no temporary file (study.outputs)."""
    outputs.atomic_write(path, text)


def read_part(path: Path) -> dict[tuple[str, int], list[dict]]:
    """Rows already written for a participant, grouped by (task, episode)."""
    if not path.exists():
        return {}
    out: dict[tuple[str, int], list[dict]] = {}
    with open(path, encoding="utf-8", newline="") as f:
        for row in csv.DictReader(f):
            out.setdefault((row["task"], int(row["episode"])), []).append(row)
    return out


def _fmt(v: float) -> str:
    return repr(round(float(v), 10))


# ---- one participant ---------------------------------------------------------------------------
@dataclass
class Job:
    """What a worker process needs to run one participant (picklable)."""

    protocol_path: str
    out: str
    index: int
    checkpoints: str = "models/pilot"  # the models folder (shipped format or a raw checkpoints/ folder)
    seed: int | None = None  # overrides the protocol's study.seed (model sampling seeds)
    stream: str | None = None  # gRPC URL of a Rerun viewer to stream to, besides the .rrd file
    bf16: bool | None = None  # bf16 autocast in the live beliefs; None: where this CPU has it natively


_RESOURCES: dict[tuple, tuple] = {}  # per worker process: (task, methods, checkpoints) -> loaded


def _task_resources(task, methods: tuple[str, ...], checkpoints: str) -> tuple:
    """A task's trained models and world classifier, loaded once per worker process (a worker
    runs several participants; the checkpoints do not change during a study)."""
    from study.models.store import load_classifier, load_task_models

    key = (task.name, methods, checkpoints)
    if key not in _RESOURCES:
        models = load_task_models(task.name, list(methods), task.modality_specs(), Path(checkpoints))
        clf = load_classifier(task.name, "world", Path(checkpoints))
        _RESOURCES[key] = (models, clf)
    return _RESOURCES[key]


def measure_step(lives: dict, arrays: dict, truth, clf, views: int, human: dict | None = None) -> tuple[dict, dict]:
    """Update every method's belief with one step and score it.

    Returns, per method, what the recording shows (belief histograms and sampled human views) and
    the measures: KL of the robot's and of the predicted human's belief against the Bayes
    posterior of what the participant has communicated (`truth.robot_belief`), and the share of
    human-belief samples consistent with it.
    """
    from study.evaluation import metrics

    k = len(truth.classes)
    target = truth.robot_belief
    beliefs, values = {}, {}
    for m, lb in lives.items():
        lb.observe(arrays, human=human)
        robot_labels = clf.predict(np.asarray(lb.sample_world()["world_image"]))
        human_labels = clf.predict(np.asarray(lb.predict_human_belief()["world_image"]))
        human_views = np.asarray(lb.predict_human_view(arrays["human_pose"], n=views)["robot_image"])
        p_robot, p_human = metrics.histogram(robot_labels, k), metrics.histogram(human_labels, k)
        values[m] = {"robot_belief_kl": metrics.kl(p_robot, target),
                     "human_belief_kl": metrics.kl(p_human, target),
                     "human_belief_consistent": metrics.consistent_share(human_labels, target)}
        beliefs[m] = {"robot_belief": p_robot, "human_belief": p_human, "human_views": human_views}
    return beliefs, values


def run_participant(job: Job, progress: bool = False, protocol: Protocol | None = None) -> dict:
    """Run one participant end to end; returns a summary (rows written, seconds, rerun cost).

    `protocol`, when given, is used instead of loading `job.protocol_path` (a Ray worker gets the
    validated protocol from the driver and has no copy of its file)."""
    import torch

    from leapt.live import LiveBelief
    from leapt.train import code_version
    from study.recording.writer import SessionRecording, dialog_entry, verify_recording
    from study.session.query_policy import TaskDesign, result_fields
    from study.tasks import make_task
    from study.tasks.snapshot import scene_snapshot

    torch.set_num_threads(1)
    protocol = protocol if protocol is not None else load_protocol(job.protocol_path)
    spec = protocol.participants[job.index]
    out = Path(job.out)
    parts = out / "parts"
    parts.mkdir(parents=True, exist_ok=True)
    part_path, done_path = parts / f"{spec.id}.csv", parts / f"{spec.id}.done"
    if done_path.exists():
        return {"participant": spec.id, "skipped": True}
    if not all(outputs.is_within(p, out) for p in (part_path, done_path, out / f"{spec.id}.rrd")):
        raise UserError(f"{job.protocol_path}: participant id {spec.id!r} would write outside {out}; fix the id")
    stored = read_part(part_path)
    order = protocol.task_order(job.index)
    props = {"study": protocol.study, "participant": spec.id, "protocol_sha256": protocol.sha256,
             "code_version": code_version(), "kind": spec.kind,
             "seeds": {"participant": spec.seed, "study": protocol.seed}, "task_order": ",".join(order)}
    rec = None
    if protocol.record != "none":
        rec = SessionRecording(out / f"{spec.id}.rrd", props, list(protocol.methods), order, stream=job.stream,
                               query_gains=protocol.query_design, images=protocol.record == "full")
        _OPEN[out / f"{spec.id}.rrd"] = rec  # closed and removed by _run_guarded if this run fails
    t_start, rerun_s, session_time = time.perf_counter(), 0.0, 0.0
    written = []
    for task_name in order:
        # closed however the run ends: an EGL context left to the interpreter's exit raises there
        with closing(make_task(task_name)) as task:
            models, clf = _task_resources(task, tuple(protocol.methods), job.checkpoints)
            participant = make_participant(protocol, spec, task_name)
            # bf16 autocast where the CPU has it natively (1.5x faster live steps with AMX, slower
            # emulated); deterministic on one thread either way, and named in session.json
            bf16 = native_bf16() if job.bf16 is None else job.bf16
            lives = {m: LiveBelief(models.models[m], models.perspective, n=protocol.particles, bf16=bf16,
                                   resample_streams=task.static_hidden_state)
                     for m in protocol.methods}
            # the query design (study.session.query_policy): policy conditions x episodes, the human's pose;
            # without one: the task's scripted policy over the protocol's episodes, as always
            design = TaskDesign(protocol, task, lives, clf, job.checkpoints)
            fields = result_fields(protocol, RESULT_FIELDS + DIALOGUE_FIELDS)
            for plan in protocol.episode_plan(job.index, task_name):
                episode, seed, policy = plan.episode, plan.seed, design.policy(plan)
                study_seed = protocol.seed if job.seed is None else job.seed
                for i, lb in enumerate(lives.values()):
                    lb.reset(seed=int(np.random.SeedSequence([study_seed, spec.seed, episode, i]).generate_state(1)[0]))
                rows: list[dict] = []
                for d in dialogue_steps(task, policy, participant, plan.prompt_episode, seed,
                                        options=design.reset_options(plan)):
                    step = d.step
                    decision = design.track(d)
                    if d.query is not None:
                        session_time += STEP_SECONDS + (d.response_time or 0.0)
                    dialog = (dialog_entry(task.vocab.query_text[d.query], task.vocab.answer_label[step.message],
                                           d.response_time) if d.query not in (None, "none") else None)
                    beliefs, values = measure_step(lives, task.step_arrays(step), step.truth, clf, views=min(8, protocol.particles),
                                                   human=task.human_stream_inputs(step))
                    talk = exchange_columns(d, _fmt)
                    for m in lives:
                        for measure in MEASURES:
                            rows.append({"study": protocol.study, "participant": spec.id, "task": task_name,
                                         "method": m, "episode": episode, "step": step.t, "measure": measure,
                                         "value": _fmt(values[m][measure]), **talk, **design.columns(plan)})
                    kls = {name: {m: values[m][f"{name}_kl"] for m in lives} for name in ("robot_belief", "human_belief")}
                    t0 = time.perf_counter()
                    if rec is not None:
                        rec.log_step(task_name, episode, step, scene_snapshot(task), beliefs, kls, dialog,
                                     session_time=session_time, decision=decision)
                    rerun_s += time.perf_counter() - t0
                rows += design.episode_rows(plan, {"study": protocol.study, "participant": spec.id, "task": task_name},
                                            step, values, _fmt)
                key = (task_name, episode)
                as_text = [{f: str(r.get(f, "")) for f in fields} for r in rows]  # episode rows: no dialogue
                if key in stored:
                    if stored[key] != as_text:
                        raise UserError(f"{part_path}: {spec.id} {task_name} episode {episode} no longer reproduces "
                                        "the rows written before the interruption (code or models changed); "
                                        "start the study afresh with --fresh")
                else:
                    stored[key] = as_text
                    written.append(key)
                    all_rows = [r for rs in stored.values() for r in rs]
                    atomic_write(part_path, rows_to_csv(all_rows, header=True, fields=fields))
            if isinstance(participant, ReplayParticipant):
                participant.assert_consumed(protocol.episodes_per_task)
    t0 = time.perf_counter()
    if rec is not None:
        rec.close()
        rerun_s += time.perf_counter() - t0
        verify_recording(out / f"{spec.id}.rrd")
    atomic_write(done_path, json.dumps({"participant": spec.id, "episodes": len(stored)}) + "\n")
    _OPEN.pop(out / f"{spec.id}.rrd", None)
    return {"participant": spec.id, "skipped": False, "written": len(written),
            "seconds": time.perf_counter() - t_start, "rerun_seconds": rerun_s}


_OPEN: dict[Path, object] = {}  # recordings of the participant running in this process


def _run_guarded(job: Job, protocol: Protocol | None = None) -> dict:
    """`run_participant`, and on any failure or stop: close and remove its unfinished recording
    (a rerun rebuilds it; no partial .rrd is left as if complete), turn a full disk and a key log
    that diverges into one-sentence UserErrors (picklable, for worker processes)."""
    try:
        return run_participant(job, protocol=protocol)
    except BaseException as err:
        for path, rec in list(_OPEN.items()):
            try:
                rec.close()  # type: ignore[attr-defined]
            except Exception:  # noqa: BLE001 - the file is removed anyway
                pass
            Path(path).unlink(missing_ok=True)
            _OPEN.pop(path, None)
        if isinstance(err, KeyLogError):
            raise UserError(f"{err}; re-record it with `leapt-study record` or fix the protocol") from None
        if isinstance(err, OSError) and err.errno in outputs.DISK_FULL:
            spec = (protocol or load_protocol(job.protocol_path)).participants[job.index]
            where = err.filename or Path(job.out) / f"{spec.id}.rrd"
            raise outputs.write_error(where, err) from None
        raise


def _worker_init() -> None:
    """Workers ignore Ctrl-C: the main process stops them (Pool.terminate) and cleans up."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


# ---- the whole study ---------------------------------------------------------------------------
SESSION_FILES = ("results.csv", "timing.json", "report.md", "report.html")


def _read_manifest(path: Path) -> dict:
    """An existing session.json, or a UserError saying why it cannot be used."""
    try:
        old = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise UserError(f"{path}: cannot be read as a session manifest ({type(err).__name__}); nothing "
                        "was changed; move the folder aside or choose another --out") from None
    if not isinstance(old, dict):
        raise UserError(f"{path}: is not a session manifest (not a JSON object); nothing was changed; "
                        "move the folder aside or choose another --out")
    return old


def check_out_folder(protocol: Protocol, out: Path, fresh: bool) -> dict | None:
    """Refuse an output folder this session must not write into; returns the earlier session's
    manifest there (None for a new or empty folder). Changes nothing.

    A folder with files but no session.json is not a session folder, with or without --fresh;
    one holding another study is refused; one holding another protocol of this study needs --fresh.
    """
    outputs.check_output_dir(out, "--out")
    manifest_path = out / "session.json"
    if not manifest_path.is_file():
        others = sorted(p.name for p in out.iterdir() if p.name != "session.json.tmp") if out.is_dir() else []
        if others:
            shown = ", ".join(others[:3]) + (", ..." if len(others) > 3 else "")
            raise UserError(f"{out}: holds files ({shown}) but no session.json, so it is no session folder of "
                            f"study {protocol.study!r}; nothing was changed; choose an empty or new --out")
        return None
    old = _read_manifest(manifest_path)
    if old.get("study") != protocol.study:
        raise UserError(f"{manifest_path}: holds a session of study {old.get('study')!r}, not {protocol.study!r}; "
                        "nothing was changed; choose another --out")
    if not fresh and old.get("protocol_sha256") != protocol.sha256:
        raise UserError(f"{out}: holds a session of another protocol (or an edited one); "
                        "pass --fresh to start over or --out for a new folder")
    return old


def clear_previous_session(out: Path, old: dict) -> None:
    """--fresh: remove exactly the files the earlier session (manifest `old`) wrote in `out`:
    its participants' parts and recordings, results, timing and report. Anything else stays."""
    people = old.get("participants") if isinstance(old.get("participants"), list) else []
    ids = [p.get("id") for p in people if isinstance(p, dict)]
    ids = [i for i in ids if isinstance(i, str) and id_problem(i) is None]
    tasks = [t for t in old.get("tasks", []) if t in study_tasks()] if isinstance(old.get("tasks"), list) else []
    names = [*(f"parts/{i}{ext}" for i in ids for ext in (".csv", ".csv.tmp", ".done", ".done.tmp")),
             *(f"{i}.rrd" for i in ids), *SESSION_FILES, *(f"{n}.tmp" for n in SESSION_FILES),
             *(f"figures/{t}_{kind}.png" for t in tasks for kind in ("box", "kl_steps"))]
    for name in names:
        (out / name).unlink(missing_ok=True)
    for sub in ("parts", "figures"):
        if (out / sub).is_dir() and not any((out / sub).iterdir()):
            (out / sub).rmdir()


def _remove_unfinished(protocol: Protocol, out: Path) -> None:
    """After a stop: the temporary files an interrupted atomic write may leave, and the recordings
    of participants that did not finish (a stopped worker cannot remove its own; a rerun
    rebuilds them)."""
    names = [*(f"parts/{s.id}{ext}.tmp" for s in protocol.participants for ext in (".csv", ".done")),
             *(f"{n}.tmp" for n in ("session.json", *SESSION_FILES)),
             *(f"{s.id}.rrd" for s in protocol.participants if not (out / "parts" / f"{s.id}.done").exists())]
    for name in names:
        (out / name).unlink(missing_ok=True)


@contextmanager
def _clean_stop(protocol: Protocol, out: Path) -> Iterator[None]:
    """Ctrl-C (SIGINT) and SIGTERM stop the session cleanly: workers are stopped, temporary
    files removed, finished participants kept, and one sentence says how to resume."""
    def on_term(signum: int, frame: object) -> None:
        raise Stopped("stopped", signum)

    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, on_term) if main else None
    try:
        yield
    except KeyboardInterrupt as err:
        signum = getattr(err, "signum", signal.SIGINT)
        _remove_unfinished(protocol, out)
        done = sum((out / "parts" / f"{s.id}.done").exists() for s in protocol.participants)
        raise Stopped(f"stopped by {signal.Signals(signum).name}: {done} of {len(protocol.participants)} "
                      f"participant(s) finished and kept in {out}; run the same command again to resume",
                      signum) from None
    finally:
        if main:
            signal.signal(signal.SIGTERM, previous)


def _manifest(protocol: Protocol, out: Path, checksums: dict) -> dict:
    from leapt.train import code_version
    from study.session.query_policy import manifest_entries

    return {
        "study": protocol.study, "protocol_file": str(protocol.path), "protocol_sha256": protocol.sha256,
        "protocol": protocol.raw, "code_version": code_version(), "tasks": list(protocol.tasks),
        "methods": list(protocol.methods), "episodes_per_task": protocol.episodes_per_task,
        "particles": protocol.particles, "seed": protocol.seed, "counterbalance": protocol.counterbalance, "dv": "human_belief_kl",
        "measures": list(MEASURES), "model_preset": protocol.preset, "checkpoints": checksums,
        "participants": [{"id": s.id, "kind": "replay" if s.kind == "keylog" else s.kind, "task_order": protocol.task_order(i), "seed": s.seed,
                          "recording": None if protocol.record == "none" else f"{s.id}.rrd"}
                         for i, s in enumerate(protocol.participants)],
        "record": protocol.record,
        "autocast": "bf16" if native_bf16() else "fp32",  # the live beliefs' arithmetic (leapt.nets.native_bf16)
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        **manifest_entries(protocol),  # conditions, condition orders, human poses (query designs only)
    }


def check_models(protocol: Protocol, models: Path) -> dict:
    """Load every model and world classifier the protocol needs from `models` (never trains);
    returns the weights' checksums per task. A missing or stale model is a one-sentence UserError
    naming `leapt-study train --preset P --task T` (or `make models`)."""
    from study.models.store import load_classifier, load_task_models
    from study.session.query_policy import needs_ego_classifier
    from study.tasks import make_task

    checksums = {}
    for task_name in protocol.tasks:
        task = make_task(task_name)
        try:
            checksums[task_name] = load_task_models(task_name, list(protocol.methods), task.modality_specs(),
                                                    models, preset=protocol.preset).checksums
        finally:
            task.close()
        load_classifier(task_name, "world", models)
        if needs_ego_classifier(protocol):  # an information-gain policy reads a method's visual PT
            load_classifier(task_name, "ego", models)
    return checksums


def prepare(protocol: Protocol, out: Path, fresh: bool = False, checkpoints: Path = Path("models/pilot")) -> bool:
    """Check the models (before touching the output folder), then the folder, and write the
    session manifest. Nothing is trained here. Returns whether the live beliefs autocast to bf16:
    as this CPU allows for a new session, as session.json says for a resumed one (so that it
    reproduces the rows it already wrote)."""
    checksums = check_models(protocol, checkpoints)
    manifest_path = out / "session.json"
    old = check_out_folder(protocol, out, fresh)
    if fresh and old is not None:
        clear_previous_session(out, old)
    out.mkdir(parents=True, exist_ok=True)
    (out / "session.json.tmp").unlink(missing_ok=True)
    if old is None or fresh:
        manifest = _manifest(protocol, out, checksums)
        atomic_write(manifest_path, json.dumps(manifest, indent=2) + "\n")
        return manifest["autocast"] == "bf16"
    return old.get("autocast", "bf16") == "bf16"  # sessions before the field always autocast


def assemble_results(protocol: Protocol, out: Path) -> Path:
    """Concatenate the participants' rows, in protocol order, into `results.csv`."""
    header, body = None, []
    for spec in protocol.participants:
        text = (out / "parts" / f"{spec.id}.csv").read_text(encoding="utf-8")
        first, _, rest = text.partition("\n")
        header = header or first
        body.append(rest)
    atomic_write(out / "results.csv", header + "\n" + "".join(body))
    return out / "results.csv"


def run_study(protocol_path: str | Path, out: str | Path | None = None, jobs: int = 1, fresh: bool = False,
              report: bool = True, seed: int | None = None, checkpoints: str | Path = "models/pilot",
              stream: str | None = None, executor: str = "local", address: str | None = None) -> Path:
    """Run (or resume) every participant of a protocol; returns the recordings folder.

    `executor` is "local" (a process pool of `jobs` workers) or "ray" (one Ray task per
    participant, on a local loopback cluster of `jobs` CPUs or the cluster at `address`; see
    study.session.executors and docs/SCALE.md); both give byte-identical results.

    `checkpoints` is the models folder (shipped format, or a raw training folder); `stream` a
    gRPC URL of a Rerun viewer that every participant's recording is also streamed to."""
    protocol = load_protocol(protocol_path)
    out = Path(out) if out else Path("recordings") / protocol.study
    check_out_folder(protocol, out, fresh)
    check_keylogs(protocol)
    dry_replay(protocol)
    with _clean_stop(protocol, out):
        return _run_study(protocol, out, jobs, fresh, report, seed, checkpoints, stream, executor, address)


def _run_study(protocol: Protocol, out: Path, jobs: int, fresh: bool, report: bool, seed: int | None,
               checkpoints: str | Path, stream: str | None, executor: str = "local",
               address: str | None = None) -> Path:
    from multiprocessing import get_context

    from tqdm import tqdm

    bf16 = prepare(protocol, out, fresh, Path(checkpoints))
    # who is finished is decided here, before any worker starts: a rerun of a finished study
    # spawns nothing (each spawned worker costs seconds of imports before it can say "skipped")
    finished = [(out / "parts" / f"{s.id}.done").exists() for s in protocol.participants]
    job_list = [Job(str(protocol.path), str(out), i, str(checkpoints), seed, stream, bf16)
                for i, done in enumerate(finished) if not done]
    t0 = time.perf_counter()
    summaries = [{"participant": s.id, "skipped": True} for s, done in zip(protocol.participants, finished, strict=True)
                 if done]
    try:
        with tqdm(total=len(protocol.participants), initial=len(summaries),
                  desc=f"{protocol.study}: participants", unit="participant") as bar:
            # (closed on errors too, so that a message starts on its own line)
            if not job_list:
                pass  # every participant finished earlier: no worker, no cluster
            elif executor == "ray":
                from study.session.executors import run_on_ray

                summaries += run_on_ray(protocol, out, jobs, job_list, str(checkpoints), address, bar)
            elif jobs <= 1:
                for job in job_list:
                    summaries.append(_run_guarded(job))
                    bar.update(1)
            else:
                # spawn, not fork: each worker opens its own EGL context and torch state. A Pool, not
                # an executor: on Ctrl-C, SIGTERM or an error, leaving the block terminates the workers.
                with get_context("spawn").Pool(processes=min(jobs, len(job_list)), initializer=_worker_init) as pool:
                    for summary in pool.imap(_run_guarded, job_list):
                        summaries.append(summary)
                        bar.update(1)
                    pool.close()
                    pool.join()
    except UserError:  # one participant failed: the others' stopped workers left unfinished files
        _remove_unfinished(protocol, out)
        raise
    results = assemble_results(protocol, out)
    wall = time.perf_counter() - t0
    print_summary(protocol, results, summaries, wall)
    ran = [s for s in summaries if not s.get("skipped")]
    timing = {"wall_s": wall, "jobs": jobs, "executor": executor, "participants_run": len(ran),
              "participant_work_s": sum(s.get("seconds", 0.0) for s in ran),
              "rerun_s": sum(s.get("rerun_seconds", 0.0) for s in ran)}
    atomic_write(out / "timing.json", json.dumps(timing, indent=2) + "\n")
    if report:
        from study.analysis.report import write_report

        md, page = write_report(out)
        print(f"report: {md} and {page}")
    return out


def print_summary(protocol: Protocol, results: Path, summaries: list[dict], wall: float) -> None:
    """Mean of the dependent variable per task and method, and where the time went."""
    import pandas as pd

    df = pd.read_csv(results)
    dv = df[df.measure == "human_belief_kl"].groupby(["task", "method"])["value"].mean().unstack()
    ran = [s for s in summaries if not s.get("skipped")]
    rerun = sum(s.get("rerun_seconds", 0.0) for s in ran)
    busy = sum(s.get("seconds", 0.0) for s in ran)
    print(f"\n{protocol.study}: {len(protocol.participants)} participants "
          f"({len(ran)} run now, {len(summaries) - len(ran)} already finished) in {wall:.1f} s")
    if busy:
        print(f"Rerun logging: {rerun:.1f} s of {busy:.1f} s of participant work ({100 * rerun / busy:.1f}%)")
    print("mean human-belief KL (lower is better):")
    print(dv[[m for m in protocol.methods if m in dv.columns]].round(3).to_string())
    print(f"results: {results}")
