"""Study sessions: run (or resume) every participant of a protocol, locally or on Ray, then
assemble the results and write the report.

The levels of a session, each a small function (PsychoPy-style): the study here, then per
participant, task, episode and step in `study.session.levels`; the output folder, manifest and
models check in `study.session.folder`. Who still has to run is decided here, in the parent, before
any worker starts; a rerun of a finished study starts none.
"""

from __future__ import annotations

import json
import multiprocessing
import time
from pathlib import Path

from tqdm import tqdm

from study import outputs
from study.analysis.report import write_report
from study.errors import UserError
from study.results import DV
from study.session.enrolment import check_keylogs, check_web_jobs, dry_replay
from study.session.executors import run_on_ray
from study.session.folder import (
    assemble_results,
    check_out_folder,
    clean_stop,
    prepare,
    remove_unfinished,
)
from study.session.integrity import finished_participants
from study.session.levels import Job, run_guarded, worker_init
from study.session.protocol.load import Protocol, load_protocol


def run_study(protocol_path: str | Path | Protocol, out: str | Path | None = None, jobs: int = 1, fresh: bool = False,
              report: bool = True, seed: int | None = None, checkpoints: str | Path = "models/pilot",
              stream: str | None = None, executor: str = "local", address: str | None = None) -> Path:
    """Run (or resume) every participant of a protocol; returns the recordings folder.

    `executor` is "local" (a process pool of `jobs` workers) or "ray" (one Ray task per
    participant, on a local loopback cluster of `jobs` CPUs or the cluster at `address`; see
    study.session.executors and docs/SCALE.md); both give byte-identical results.

    `checkpoints` is the models folder (shipped format, or a raw training folder); `stream` a
    gRPC URL of a Rerun viewer that every participant's recording is also streamed to.
    `protocol_path` may be a protocol `load_protocol` returned already (the CLI checks it before
    the heavy imports)."""
    protocol = protocol_path if isinstance(protocol_path, Protocol) else load_protocol(protocol_path)
    out = Path(out) if out else Path("recordings") / protocol.study
    old = check_out_folder(protocol, out, fresh)
    check_keylogs(protocol)
    check_web_jobs(protocol, jobs, executor)
    dry_replay(protocol)
    with clean_stop(protocol, out):
        return _run_study(protocol, out, jobs, fresh, report, seed, checkpoints, stream, executor, address, old)


def _run_study(protocol: Protocol, out: Path, jobs: int, fresh: bool, report: bool, seed: int | None,
               checkpoints: str | Path, stream: str | None, executor: str = "local",
               address: str | None = None, old: dict | None = None) -> Path:
    bf16 = prepare(protocol, out, fresh, Path(checkpoints), old=old, seed=seed)
    # who is finished is decided here, before any worker starts: a rerun of a finished study
    # spawns nothing (each spawned worker costs seconds of imports before it can say "skipped");
    # a finished participant whose part or recording no longer matches its marker runs again
    finished = finished_participants(protocol, out)
    # every worker (pool or Ray) runs this validated protocol object; none reads the file again
    job_list = [Job(protocol, str(out), i, str(checkpoints), seed, stream, bf16)
                for i, done in enumerate(finished) if not done]
    t0 = time.perf_counter()
    summaries = [{"participant": s.id, "skipped": True} for s, done in zip(protocol.participants, finished, strict=True)
                 if done]
    try:
        with tqdm(total=len(protocol.participants), initial=len(summaries),
                  desc=f"{protocol.study}: participants", unit="participant") as bar:
            # (closed on errors too, so that a message starts on its own line); with every
            # participant finished earlier, job_list is empty: no worker, no cluster
            if job_list:
                summaries += _run_jobs(protocol, out, jobs, job_list, str(checkpoints), executor, address, bar)
    except UserError:  # one participant failed: the others' stopped workers left unfinished files
        remove_unfinished(protocol, out)
        raise
    results = assemble_results(protocol, out)
    wall = time.perf_counter() - t0
    print_summary(protocol, results, summaries, wall)
    ran = [s for s in summaries if not s.get("skipped")]
    timing = {"wall_s": wall, "jobs": jobs, "executor": executor, "participants_run": len(ran),
              "participant_work_s": sum(s.get("seconds", 0.0) for s in ran),
              "rerun_s": sum(s.get("rerun_seconds", 0.0) for s in ran)}
    outputs.atomic_write(out / "timing.json", json.dumps(timing, indent=2) + "\n")
    if report:
        md, page = write_report(out)
        print(f"report: {md} and {page}")
    return out


def _run_jobs(protocol: Protocol, out: Path, jobs: int, job_list: list[Job], checkpoints: str, executor: str,
              address: str | None, bar: tqdm) -> list[dict]:
    """Run the unfinished participants: on Ray, in this process (--jobs 1) or in a process pool."""
    if executor == "ray":
        return run_on_ray(protocol, out, jobs, job_list, checkpoints, address, bar)
    summaries = []
    if jobs <= 1:
        for job in job_list:
            summaries.append(run_guarded(job))
            bar.update(1)
        return summaries
    # spawn, not fork: each worker opens its own EGL context and torch state. A Pool, not an
    # executor: on Ctrl-C, SIGTERM or an error, leaving the block terminates the workers.
    with multiprocessing.get_context("spawn").Pool(processes=min(jobs, len(job_list)), initializer=worker_init) as pool:
        for summary in pool.imap(run_guarded, job_list):
            summaries.append(summary)
            bar.update(1)
        pool.close()
        pool.join()
    return summaries


def print_summary(protocol: Protocol, results: Path, summaries: list[dict], wall: float) -> None:
    """Mean of the dependent variable per task and method, and where the time went."""
    import pandas as pd

    df = pd.read_csv(results)
    dv = df[df.measure == DV].groupby(["task", "method"])["value"].mean().unstack()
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
