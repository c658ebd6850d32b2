"""Helpers of the reliability tests: a study bound to freshly recorded key logs (no models needed),
and the one-sentence checks every refusal must pass (leaving every file as it was)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from participants.base import Participant, QueryPrompt, Response
from participants.keylog import KeyEvent, KeyLogHeader, KeyLogWriter
from participants.scripted import ScriptedParams, ScriptedParticipant

PROTOCOL = """[study]
id = "kl"
seed = 0
tasks = [{tasks}]
methods = ["leapt_gru", "baseline_s"]
episodes_per_task = {episodes}
particles = 8

[[participants]]
id = "K01"
kind = "keylog"
seed = 11
keylogs = {{ {logs} }}
"""


class _Logging(Participant):
    """A scripted participant whose answers are written to a key log as key presses."""

    def __init__(self, writer: KeyLogWriter, seed: int) -> None:
        self.inner = ScriptedParticipant("K01", ScriptedParams(seed=seed, error_rate=0.2, coarse_rate=0.2))
        self.participant_id = "K01"
        self.writer, self.t = writer, 0.0

    def answer(self, prompt: QueryPrompt) -> Response:
        r = self.inner.answer(prompt)
        self.t = round(self.t + r.response_time + 0.5, 6)
        self.writer.write(KeyEvent(t=self.t, episode=prompt.episode, step=prompt.step, query=prompt.query,
                                   key=prompt.option(r.symbol).key, symbol=r.symbol, rt=r.response_time))
        return r


def keylog_study(root: Path, tasks: tuple[str, ...] = ("fetch_tool",), episodes: int = 1) -> tuple[Path, dict[str, Path]]:
    """A protocol with one key-log participant, and a valid key log per task bound to it."""
    from study.session.dialogue import dialogue_steps, session_episode_seed
    from study.tasks import make_policy, make_task

    root.mkdir(parents=True, exist_ok=True)
    logs = {t: root / f"K01_{t}.jsonl" for t in tasks}
    text = PROTOCOL.format(tasks=", ".join(f'"{t}"' for t in tasks), episodes=episodes,
                           logs=", ".join(f'{t} = "{p.name}"' for t, p in logs.items()))
    proto = root / "kl.toml"
    proto.write_text(text)
    sha = hashlib.sha256(proto.read_bytes()).hexdigest()
    seeds = [session_episode_seed(11, e) for e in range(episodes)]
    for t, path in logs.items():
        writer = KeyLogWriter(path, KeyLogHeader(task=t, participant="K01", protocol_checksum=sha,
                                                 seeds={"session": 11, "episodes": seeds}))
        task = make_task(t)
        policy, person = make_policy(task), _Logging(writer, seed=3)
        for e, s in enumerate(seeds):
            for _ in dialogue_steps(task, policy, person, e, s):
                pass
        task.close()
        writer.close()
    return proto, logs


def lines(path: Path) -> list[dict]:
    """A key log's lines as JSON objects."""
    return [json.loads(ln) for ln in path.read_text().splitlines()]


def write_lines(path: Path, objs: list) -> None:
    path.write_text("".join((o if isinstance(o, str) else json.dumps(o)) + "\n" for o in objs))


def one_sentence(err: str, *names: str) -> str:
    """The last stderr line of a refused command; asserts it is the only error line, names
    everything in `names` and carries no traceback."""
    assert "Traceback" not in err, err
    msgs = [ln for ln in err.strip().splitlines() if ln.startswith("leapt-study")]
    assert len(msgs) == 1, err
    msg = msgs[0]
    assert ": error: " in msg, msg
    for n in names:
        assert n in msg, (n, msg)
    return msg


def snapshot(root: Path) -> dict[Path, bytes]:
    """Every file under `root`, with its bytes."""
    return {p: p.read_bytes() for p in root.rglob("*") if p.is_file()}


def refused(root: Path, argv: list[str], capsys: Any, *names: str) -> str:
    """Runs `leapt-study argv`: it exits 2 with :func:`one_sentence` naming all of `names` and
    changes no file under `root`; returns the sentence."""
    from study.cli import main

    before = snapshot(root)
    assert main(argv) == 2
    msg = one_sentence(capsys.readouterr().err, *names)
    assert snapshot(root) == before, "a refused command changed files"
    return msg
