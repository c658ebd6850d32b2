"""Who takes part in a session: the participant object of each protocol entry, its practice
episode, and the checks of recorded key logs before any work (they must fit the protocol and
replay to the end)."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from participants.base import Participant
from participants.keylog import PRACTICE_EPISODE, UNBOUND, KeyLogError, read_keylog
from participants.replay import ReplayParticipant
from participants.scripted import ScriptedParams, ScriptedParticipant
from study.errors import UserError
from study.session.dialogue import dialogue_steps
from study.session.protocol.load import EpisodePlan, ParticipantSpec, Protocol
from study.tasks import make_policy, make_task
from study.web.people import keylog_path, practice_seed, web_header, web_participant


@dataclass(frozen=True)
class PracticePlan(EpisodePlan):
    """A task's practice episode (episode and prompt episode -1): run and recorded like any other,
    its exchanges in trials.csv marked practice, none of its rows in results.csv."""

    practice: bool = True


def make_participant(protocol: Protocol, spec: ParticipantSpec, task: str, live_task: Any = None,
                     out: Path | None = None) -> Participant:
    """The participant object of `spec` for one task. A web participant needs the running task
    (`live_task`, whose state its page shows) and the session folder `out` (its key logs)."""
    if spec.kind == "scripted":
        params = ScriptedParams(seed=spec.seed, **spec.params) if spec.params else ScriptedParams.individual(spec.seed)
        return ScriptedParticipant(spec.id, params)
    if spec.kind == "web":
        if live_task is None or out is None:
            raise ValueError(f"web participant {spec.id} needs the running task and the session folder")
        return web_participant(protocol, spec, live_task, Path(out))
    try:
        return ReplayParticipant(spec.keylogs[task], task=task, protocol_checksum=bound_checksum(protocol, spec))
    except KeyLogError as err:
        raise UserError(str(err)) from None


def bound_checksum(protocol: Protocol, spec: ParticipantSpec) -> str:
    """The protocol checksum `spec`'s key logs must carry: this protocol's, or that of the file
    its `recorded_under` names ("unbound" for logs recorded without --protocol)."""
    return spec.recorded_under or protocol.sha256


def practice_plan(protocol: Protocol, index: int, task: str) -> list[PracticePlan]:
    """The practice episode of participant `index` in `task` (a list of one), or [] without one: a
    web participant has one unless its protocol entry says `practice = false`; a key-log
    participant where its log recorded one (its header's `seeds.practice`)."""
    spec = protocol.participants[index]
    seed = None
    if spec.kind == "web" and spec.web is not None and spec.web.practice:
        seed = practice_seed(spec.seed)
    elif spec.kind == "keylog":
        seed = read_keylog(spec.keylogs[task], tolerate_truncation=True).header.seeds.get("practice")
    if seed is None:
        return []
    return [PracticePlan(PRACTICE_EPISODE, PRACTICE_EPISODE, seed, protocol.condition_order(index)[0], None)]


def _binding_problem(protocol: Protocol, spec: ParticipantSpec, index: int, recorded: str) -> str | None:
    """Why a key log's protocol checksum does not fit (None: it does)."""
    if recorded == bound_checksum(protocol, spec):
        return None
    if recorded == UNBOUND:
        return (f'it is unbound (recorded without --protocol, so nothing ties it to this protocol): if it '
                f'belongs to this study add recorded_under = "{UNBOUND}" to participants[{index}] (a dry '
                f"replay still checks every answer), else re-record it with --protocol {protocol.path}")
    if spec.recorded_under is not None:
        return "it was not recorded under the protocol that recorded_under names (checksum differs)"
    return ("it was recorded under another version of the protocol (checksum differs; if it was recorded "
            "under another protocol file, e.g. its web session's, name that file in recorded_under)")


def check_keylogs(protocol: Protocol) -> None:
    """Every key log reads, is for its task and protocol, and has the protocol's episode seeds;
    every web participant can run here (see :func:`check_web`)."""
    check_web(protocol)
    for index, spec in enumerate(protocol.participants):
        for task, path in spec.keylogs.items() if spec.kind == "keylog" else ():
            try:
                log = read_keylog(path)
            except KeyLogError as err:
                raise UserError(str(err)) from None
            h = log.header
            problems = []
            if h.task != task:
                problems.append(f"it was recorded for task {h.task!r}")
            if (binding := _binding_problem(protocol, spec, index, h.protocol_checksum)) is not None:
                problems.append(binding)
            if h.participant != spec.id:
                problems.append(f"it belongs to participant {h.participant!r}")
            wanted, recorded = protocol.episode_seeds(spec), list(h.seeds.get("episodes", []))
            if recorded[: len(wanted)] != wanted:  # a log may hold more episodes than the protocol runs
                problems.append(f"its episode seeds {recorded} do not start with the protocol's {wanted}")
            if problems:
                raise UserError(f"{path}: key log of {spec.id} for {task} does not fit {protocol.path}: "
                                f"{'; '.join(problems)}; re-record it or fix the protocol")


def check_web(protocol: Protocol) -> None:
    """Web participants: not in a study with a query design (their logs must replay as key logs,
    which answer the scripted robot at the default poses), each writing its own key logs, and an
    earlier session's log (resumed) started under this protocol."""
    web = [(i, s) for i, s in enumerate(protocol.participants) if s.kind == "web"]
    if web and protocol.query_design:
        raise UserError(f"{protocol.path}: [participants] web participants ({', '.join(s.id for _, s in web[:3])}) "
                        "cannot take part in a study with query policies, policy conditions or varied human "
                        "poses (their key logs answer the scripted robot at the default poses); use scripted "
                        "participants or remove those options")
    seen: dict[Path, str] = {}
    for i, spec in web:
        for task, path in spec.keylogs.items():
            if (other := seen.setdefault(path.resolve(), spec.id)) != spec.id:
                raise UserError(f"{protocol.path}: [participants[{i}].keylogs.{task}] {path} is also the key log "
                                f"of {other}; give every web participant its own files")
            if path.is_file() and path.stat().st_size:
                _check_started_log(protocol, spec, task, path)


def _check_started_log(protocol: Protocol, spec: ParticipantSpec, task: str, path: Path) -> None:
    """An existing key log of a web participant is resumed: it must have been started by this
    participant under this protocol."""
    try:
        header = read_keylog(path, tolerate_truncation=True).header
    except KeyLogError as err:
        raise UserError(f"{err}; move it aside to start {spec.id}'s {task} afresh") from None
    if header != web_header(protocol, spec, task):
        raise UserError(f"{path}: key log of web participant {spec.id} for {task} was started under another "
                        f"protocol, seed or episode count, so this session cannot resume it; move it aside "
                        f"to start afresh or restore {protocol.path}")


def check_web_jobs(protocol: Protocol, jobs: int, executor: str) -> None:
    """A web participant runs in the process that serves its page: refuse `jobs` > 1 or another
    executor than the local one up front (one sentence, exit 2)."""
    web = [s.id for s in protocol.participants if s.kind == "web"]
    if web and (jobs != 1 or executor != "local"):
        raise UserError(f"{protocol.path}: web participant {web[0]} takes part in a browser, and only the "
                        f"process that serves its page can run it; run the protocol with --jobs 1 (and the "
                        f"local executor), not --jobs {jobs} --executor {executor}")


def dry_replay(protocol: Protocol) -> None:
    """Replay every key log against its task and the robot policy, without models, before any
    work: an unknown key, a key/symbol mismatch, a wrong query, a missing step, a header-only log
    or answers the session never asks for (`assert_consumed`) are refused up front."""
    logs = [(i, spec, t) for i, spec in enumerate(protocol.participants) if spec.kind == "keylog" for t in protocol.tasks]
    tasks: dict[str, object] = {}
    try:
        for index, spec, name in logs:
            if name not in tasks:
                tasks[name] = make_task(name)
            task = tasks[name]
            try:
                replay = ReplayParticipant(spec.keylogs[name], task=name, protocol_checksum=bound_checksum(protocol, spec))
                policy = make_policy(task, **protocol.robot.get(name, {}))
                episodes = [(p.prompt_episode, p.seed) for p in practice_plan(protocol, index, name)]
                for episode, seed in episodes + list(enumerate(protocol.episode_seeds(spec))):
                    deque(dialogue_steps(task, policy, replay, episode, seed), maxlen=0)  # replaying is the check
                replay.assert_consumed(protocol.episodes_per_task)
            except KeyLogError as err:
                raise UserError(f"{err} (found by a dry replay of {spec.id}'s {name} log under "
                                f"{protocol.path}); re-record it with `leapt-study record` or fix "
                                "the protocol") from None
    finally:
        for task in tasks.values():
            task.close()  # type: ignore[attr-defined]


__all__ = ["PracticePlan", "bound_checksum", "check_keylogs", "check_web", "check_web_jobs", "dry_replay",
           "keylog_path", "make_participant", "practice_plan"]
