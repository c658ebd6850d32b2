"""One participant of a study session, level by level: participant -> task -> episode -> step.

Each level is a small function. A step updates every method's live belief, scores it and logs it
to the recording, and gives its result rows; an episode gives its rows to the participant's
table (`parts/<id>.csv`) and its exchanges to its trials table (`parts/<id>.trials.csv`), both
written atomically per finished episode; a task builds the live beliefs and the query design; the
participant opens the recording and closes and verifies it.

Crash safety: `parts/<id>.done` marks a participant whose recording closed and verified, with
the sha256 of its parts and recording (checked on a resume, study.session.integrity). A rerun
re-runs an interrupted participant from its start (the recording is rebuilt); rows already
written are kept and must be reproduced exactly, else it stops.
"""

from __future__ import annotations

import signal
import time
from contextlib import closing, suppress
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from leapt.live import LiveBelief
from leapt.nets import native_bf16
from leapt.train import code_version
from participants.base import Participant
from participants.keylog import KeyLogError
from participants.replay import ReplayParticipant
from study import outputs, results
from study.errors import UserError
from study.evaluation import metrics
from study.instrument.classifiers import Classifier
from study.recording.verify import verify_recording
from study.recording.writer import SessionRecording, dialog_entry
from study.session.design import TaskDesign
from study.session.dialogue import DialogueStep, dialogue_steps, exchange_columns, trial_columns
from study.session.enrolment import PracticePlan, make_participant, practice_plan
from study.session.integrity import write_marker
from study.session.loaded_models import classifier, task_models
from study.session.protocol.load import EpisodePlan, ParticipantSpec, Protocol
from study.tasks import make_task
from study.tasks.base import Task
from study.tasks.snapshot import scene_snapshot
from study.tasks.types import Truth

STEP_SECONDS = 1.0  # simulated time the robot takes per step, on top of the participant's answer
_fmt = results.format_value


@dataclass
class Job:
    """What a worker process needs to run one participant (picklable): the protocol as the parent
    validated it (a worker never reads the protocol file again), where to write, whom to run."""

    protocol: Protocol
    out: str
    index: int
    checkpoints: str = "models/pilot"  # the models folder (shipped format or a raw checkpoints/ folder)
    seed: int | None = None  # overrides the protocol's study.seed (model sampling seeds)
    stream: str | None = None  # gRPC URL of a Rerun viewer to stream to, besides the .rrd file
    bf16: bool | None = None  # bf16 autocast in the live beliefs; None: where this CPU has it natively


@dataclass
class Run:
    """One participant's run: what every level below reads, and the clocks it keeps."""

    job: Job
    protocol: Protocol
    table: results.TidyTable  # parts/<id>.csv
    trials: results.TidyTable  # parts/<id>.trials.csv
    rec: SessionRecording | None
    session_time: float = 0.0  # simulated seconds (answers plus STEP_SECONDS per query)
    rerun_s: float = 0.0  # wall seconds spent logging to Rerun
    written: list[tuple] = field(default_factory=list)

    @property
    def spec(self) -> ParticipantSpec:
        return self.protocol.participants[self.job.index]

    def base(self, task: str) -> dict[str, str]:
        return {"study": self.protocol.study, "participant": self.spec.id, "task": task}


def measure_step(lives: dict[str, LiveBelief], arrays: dict[str, np.ndarray], truth: Truth, clf: Classifier,
                 views: int, human: dict[str, np.ndarray] | None = None
                 ) -> tuple[dict[str, dict[str, np.ndarray]], dict[str, dict[str, float]]]:
    """Update every method's belief with one step and score it.

    Returns, per method, what the recording shows (belief histograms and sampled human views) and
    the measures of `results.SESSION_MEASURES`, each scored against the `Truth` attribute it
    names (the Bayes posterior of what the participant has communicated).
    """
    k = len(truth.classes)
    beliefs, values = {}, {}
    for m, lb in lives.items():
        lb.observe(arrays, human=human)
        labels = {"robot_belief": clf.predict(np.asarray(lb.sample_world()["world_image"])),
                  "human_belief": clf.predict(np.asarray(lb.predict_human_belief()["world_image"]))}
        human_views = np.asarray(lb.predict_human_view(arrays["human_pose"], n=views)["robot_image"])
        hist = {b: metrics.histogram(lab, k) for b, lab in labels.items()}
        values[m] = {}
        for measure in results.SESSION_MEASURES:
            target = getattr(truth, measure.target)
            values[m][measure.name] = (metrics.kl(hist[measure.belief], target) if measure.kind == "kl"
                                       else metrics.consistent_share(labels[measure.belief], target))
        beliefs[m] = {**hist, "human_views": human_views}
    return beliefs, values


# ---- the levels ----------------------------------------------------------------------------------
def run_step(run: Run, task: Task, lives: dict[str, LiveBelief], clf: Classifier, design: TaskDesign,
             plan: EpisodePlan, d: DialogueStep) -> tuple[list[dict], dict[str, dict[str, float]]]:
    """One step: score every method, log the step to the recording; its rows and the values."""
    step, protocol = d.step, run.protocol
    decision = design.track(d)
    if d.query is not None:
        run.session_time += STEP_SECONDS + (d.response_time or 0.0)
    dialog = (dialog_entry(task.vocab.query_text[d.query], task.vocab.answer_label[step.message], d.response_time)
              if d.query not in (None, "none") else None)
    beliefs, values = measure_step(lives, task.step_arrays(step), step.truth, clf, views=min(8, protocol.particles),
                                   human=task.human_stream_inputs(step))
    talk = exchange_columns(d, _fmt)
    rows = [{**run.base(task.name), "method": m, "episode": plan.episode, "step": step.t, "measure": measure,
             "value": _fmt(values[m][measure]), **talk, **design.columns(plan)}
            for m in lives for measure in results.MEASURE_NAMES]
    if run.rec is not None:
        t0 = time.perf_counter()
        kls = {ms.belief: {m: values[m][ms.name] for m in lives} for ms in results.SESSION_MEASURES if ms.kind == "kl"}
        run.rec.log_step(task.name, plan.episode, step, scene_snapshot(task), beliefs, kls, dialog,
                         session_time=run.session_time, decision=decision)
        run.rerun_s += time.perf_counter() - t0
    return rows, values


def run_episode(run: Run, task: Task, participant: Participant, lives: dict[str, LiveBelief], clf: Classifier,
                design: TaskDesign, plan: EpisodePlan) -> None:
    """One episode: reset the methods' sampling seeds, run its steps, add its rows to the table
    (or check that they reproduce the rows an interrupted run wrote)."""
    study_seed = run.protocol.seed if run.job.seed is None else run.job.seed
    policy = design.policy(plan)
    for i, lb in enumerate(lives.values()):
        # plan.episode % 2**32: the practice episode (-1) seeds as 2**32 - 1, every other as itself
        lb.reset(seed=int(np.random.SeedSequence([study_seed, run.spec.seed, plan.episode % 2**32, i]).generate_state(1)[0]))
    rows: list[dict] = []
    trials: list[dict] = []
    values: dict[str, dict[str, float]] = {}
    for d in dialogue_steps(task, policy, participant, plan.prompt_episode, plan.seed, options=design.reset_options(plan)):
        step_rows, values = run_step(run, task, lives, clf, design, plan, d)
        rows += step_rows
        trials += [trial_row(run, task.name, plan, talk)] if (talk := trial_columns(d, _fmt)) else []
    rows += design.episode_rows(plan, run.base(task.name), d.step, values, _fmt)  # d: the episode's last step
    key = (task.name, plan.episode)
    try:
        if not isinstance(plan, PracticePlan) and run.table.add(key, rows):  # practice: trials.csv only
            run.written.append(key)
        run.trials.add(key, trials)
    except ValueError:
        raise UserError(f"{run.table.path}: {run.spec.id} {task.name} episode {plan.episode} no longer reproduces "
                        "the rows written before the interruption (code or models changed); "
                        "start the study afresh with --fresh") from None


def trial_row(run: Run, task: str, plan: EpisodePlan, talk: dict[str, str]) -> dict[str, str | int]:
    """One row of trials.csv (study.results.TRIAL_FIELDS): the exchange and where it happened.
    Practice: whether the episode is a practice one (study.session.enrolment.practice_plan)."""
    return {**run.base(task), "condition": plan.condition.id, "human_pose": plan.pose or "default",
            "episode": plan.episode, **talk, "practice": str(isinstance(plan, PracticePlan))}


def run_task(run: Run, task_name: str) -> None:
    """One task: its models (read once per process), the live beliefs and the query design, then
    its episodes."""
    protocol, job = run.protocol, run.job
    # closed however the run ends: an EGL context left to the interpreter's exit raises there
    with closing(make_task(task_name)) as task:
        models = task_models(task, tuple(protocol.methods), job.checkpoints)
        clf = classifier(task_name, "world", job.checkpoints)
        participant = make_participant(protocol, run.spec, task_name, task, Path(job.out))
        # bf16 autocast where the CPU has it natively (1.5x faster live steps with AMX, slower
        # emulated); deterministic on one thread either way, and named in session.json
        bf16 = native_bf16() if job.bf16 is None else job.bf16
        lives = {m: LiveBelief(models.models[m], models.perspective, n=protocol.particles, bf16=bf16,
                               **task.stream_rules())
                 for m in protocol.methods}
        # the query design (study.session.design): policy conditions x episodes, the human's
        # pose; without one: the task's scripted policy over the protocol's episodes, as always
        design = TaskDesign(protocol, task, lives, clf, lambda: classifier(task_name, "ego", job.checkpoints))
        for plan in [*practice_plan(protocol, job.index, task_name), *protocol.episode_plan(job.index, task_name)]:
            run_episode(run, task, participant, lives, clf, design, plan)
        if isinstance(participant, ReplayParticipant):
            participant.assert_consumed(protocol.episodes_per_task)


def _open_recording(protocol: Protocol, job: Job, out: Path, order: list[str]) -> SessionRecording | None:
    spec = protocol.participants[job.index]
    if protocol.record == "none":
        return None
    props = {"study": protocol.study, "participant": spec.id, "protocol_sha256": protocol.sha256,
             "code_version": code_version(), "kind": spec.kind,
             "seeds": {"participant": spec.seed, "study": protocol.seed if job.seed is None else job.seed}, "task_order": ",".join(order)}
    rec = SessionRecording(out / f"{spec.id}.rrd", props, list(protocol.methods), order, stream=job.stream,
                           query_gains=protocol.query_design, images=protocol.record == "full")
    _OPEN[out / f"{spec.id}.rrd"] = rec  # closed and removed by run_guarded if this run fails
    return rec


def run_participant(job: Job, progress: bool = False) -> dict:
    """Run one participant end to end; returns a summary (rows written, seconds, rerun cost).

    It reads `job.protocol`, never the protocol file: a pool worker, a Ray worker (which has no copy
    of the file) and the parent itself run the protocol exactly as the parent validated it."""
    torch.set_num_threads(1)
    protocol = job.protocol
    spec = protocol.participants[job.index]
    out = Path(job.out)
    parts = out / "parts"
    parts.mkdir(parents=True, exist_ok=True)
    part_path, done_path = parts / f"{spec.id}.csv", parts / f"{spec.id}.done"
    trials_path = parts / f"{spec.id}.trials.csv"
    if done_path.exists():
        return {"participant": spec.id, "skipped": True}
    if not all(outputs.is_within(p, out) for p in (part_path, trials_path, done_path, out / f"{spec.id}.rrd")):
        raise UserError(f"{protocol.path}: participant id {spec.id!r} would write outside {out}; fix the id")
    fields = results.session_fields(protocol.query_design)
    order = protocol.task_order(job.index)
    t_start = time.perf_counter()
    run = Run(job, protocol, results.TidyTable(part_path, fields, key=("task", "episode")),
              results.TidyTable(trials_path, results.TRIAL_FIELDS, key=("task", "episode")),
              _open_recording(protocol, job, out, order))
    for task_name in order:
        run_task(run, task_name)
    if run.rec is not None:
        t0 = time.perf_counter()
        run.rec.close()
        run.rerun_s += time.perf_counter() - t0
        verify_recording(out / f"{spec.id}.rrd")
    write_marker(done_path, spec.id, len(run.table.groups), part_path, trials_path,
                 None if run.rec is None else out / f"{spec.id}.rrd")
    _OPEN.pop(out / f"{spec.id}.rrd", None)
    return {"participant": spec.id, "skipped": False, "written": len(run.written),
            "seconds": time.perf_counter() - t_start, "rerun_seconds": run.rerun_s}


_OPEN: dict[Path, SessionRecording] = {}  # recordings of the participant running in this process


def run_guarded(job: Job) -> dict:
    """`run_participant`, and on any failure or stop: close and remove its unfinished recording
    (a rerun rebuilds it; no partial .rrd is left as if complete), turn a full disk and a key log
    that diverges into one-sentence UserErrors (picklable, for worker processes)."""
    try:
        return run_participant(job)
    except BaseException as err:
        for path, rec in list(_OPEN.items()):
            with suppress(Exception):  # the file is removed anyway
                rec.close()
            Path(path).unlink(missing_ok=True)
            _OPEN.pop(path, None)
        if isinstance(err, KeyLogError):
            raise UserError(f"{err}; re-record it with `leapt-study record` or fix the protocol") from None
        if isinstance(err, OSError) and err.errno in outputs.DISK_FULL:
            spec = job.protocol.participants[job.index]
            where = err.filename or Path(job.out) / f"{spec.id}.rrd"
            raise outputs.write_error(where, err) from None
        raise


def worker_init() -> None:
    """Workers ignore Ctrl-C: the main process stops them (Pool.terminate) and cleans up."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)

