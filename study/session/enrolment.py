"""Who takes part in a session: the participant object of each protocol entry, and the checks of
recorded key logs before any work (they must fit the protocol and replay to the end)."""

from __future__ import annotations

from collections import deque

from participants.base import Participant
from participants.keylog import KeyLogError, read_keylog
from participants.replay import ReplayParticipant
from participants.scripted import ScriptedParams, ScriptedParticipant
from study.errors import UserError
from study.session.dialogue import dialogue_steps
from study.session.protocol.load import ParticipantSpec, Protocol
from study.tasks import make_policy, make_task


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
                    deque(dialogue_steps(task, policy, replay, episode, seed), maxlen=0)  # replaying is the check
                replay.assert_consumed(protocol.episodes_per_task)
            except KeyLogError as err:
                raise UserError(f"{err} (found by a dry replay of {spec.id}'s {name} log under "
                                f"{protocol.path}); re-record it with `leapt-study record` or fix "
                                "the protocol") from None
    finally:
        for task in tasks.values():
            task.close()  # type: ignore[attr-defined]
