"""Make the pilot key logs in participants/logs/ by driving the live keyboard session in a pty.

    .venv/bin/python tools/make_pilot_keylogs.py [--out participants/logs]

For each pilot participant and task, `leapt-study record` runs in a pseudo-terminal exactly as a
person would use it. The driver plays a careful participant: it keeps its own copy of the same
world (same task, seeds and robot policy, stepped with the answers it gives), so it sees what the
human seat sees; at each query it reads the query and the key map the terminal prints, finds the
key whose label says what it sees, thinks for a while, and presses it. Now and then its finger
slips onto a key that is not in the map; the session refuses it and it presses the right one.
Nothing is written by hand: the logs are what the live participant recorded, and each is replayed
at the end to check that it reproduces the results table recorded beside it.
"""

from __future__ import annotations

import argparse
import hashlib
import re
import sys
import time
from pathlib import Path

import numpy as np
import pexpect

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from participants.base import Participant, QueryPrompt, Response  # noqa: E402
from participants.replay import ReplayParticipant  # noqa: E402
from study.session.dialogue import run_dialogue_episode, run_episodes, session_episode_seed  # noqa: E402
from study.tasks import make_policy, make_task  # noqa: E402

PILOT = {  # participant: session seed, median think time (s), chance of a slipped key per query
    "P11": {"seed": 11, "think": 0.45, "slip": 0.10},
    "P12": {"seed": 12, "think": 0.7, "slip": 0.05},
}
TASKS = ("fetch_tool", "table_assembly")
EPISODES = 4
PROTOCOL = ROOT / "protocols" / "pilot.toml"
PROMPT_RE = re.compile(r"\[episode (\d+) step (\d+)\] Robot asks \((\w+)\)[^\n]*\n"
                       r"(?:[^\n]*your view[^\n]*\n)?((?:  \[[^\n]*\n)+)key> ")  # the key map: rows


def parse_key_map(line: str) -> dict[str, str]:
    """``[b] brown   [w] white`` -> {"brown": "b", "white": "w"}."""
    out = {}
    for part in re.split(r"\s{3}(?=\[)", line.strip()):
        m = re.fullmatch(r"\[(.)\] (.+)", part.strip())
        if m:
            out[m.group(2)] = m.group(1)
    return out


class CarefulPerson(Participant):
    """Answers the live session's prompts in the pty from what its copy of the world shows."""

    def __init__(self, child: pexpect.spawn, participant_id: str, rng: np.random.Generator,
                 think: float, slip: float) -> None:
        self.child, self.participant_id, self.rng = child, participant_id, rng
        self.think, self.slip = think, slip
        self.slips = 0

    def answer(self, prompt: QueryPrompt) -> Response:
        self.child.expect(PROMPT_RE)
        episode, step, query, key_line = self.child.match.groups()
        shown = (int(episode), int(step), query)
        if shown != (prompt.episode, prompt.step, prompt.query):
            raise RuntimeError(f"the live session asks {shown}, the driver's world "
                               f"{(prompt.episode, prompt.step, prompt.query)}")
        keys = parse_key_map(key_line)
        label = prompt.option(prompt.honest_answer).label  # what the seat shows, in words
        key = keys[label]
        time.sleep(float(self.rng.lognormal(np.log(self.think), 0.3)))
        if self.rng.random() < self.slip:
            wrong = next(k for k in "zjkgh" if k not in keys.values())
            self.child.send(wrong)
            self.child.expect("is not an answer here")
            self.slips += 1
            time.sleep(0.2)
        self.child.send(key)
        return Response(symbol=prompt.honest_answer, response_time=0.0)


def record(out: Path, pid: str, task_name: str, cfg: dict) -> Path:
    """Run one live session in a pty; returns the key-log path."""
    log = out / f"{pid}_{task_name}.jsonl"
    args = ["-m", "study.cli", "record", "--task", task_name, "--participant", pid, "--out",
            str(log), "--episodes", str(EPISODES), "--seed", str(cfg["seed"]), "--force"]
    if PROTOCOL.exists():
        args += ["--protocol", str(PROTOCOL)]
    child = pexpect.spawn(sys.executable, args, cwd=str(ROOT), encoding="utf-8", timeout=60)
    task = make_task(task_name)  # the driver's own copy of the world
    policy = make_policy(task)
    person = CarefulPerson(child, pid, np.random.default_rng(cfg["seed"]), cfg["think"], cfg["slip"])
    for e in range(EPISODES):
        run_dialogue_episode(task, policy, person, e, session_episode_seed(cfg["seed"], e))
    child.expect(pexpect.EOF)
    child.close()
    task.close()
    if child.exitstatus != 0:
        raise RuntimeError(f"record for {pid} {task_name} failed:\n{child.before}")
    log.with_suffix(".png").unlink(missing_ok=True)  # the live view is not part of the log
    print(f"{log.relative_to(ROOT)}: {sum(1 for _ in open(log)) - 1} key presses "
          f"({person.slips} refused)")
    return log


def check_replay(log: Path, task_name: str) -> None:
    """Replay the log; the results must equal the recorded table byte for byte."""
    replay = ReplayParticipant(log, task=task_name)
    task = make_task(task_name)
    tmp = log.with_suffix(".replayed.csv")
    tmp.unlink(missing_ok=True)
    run_episodes(task, make_policy(task), replay, replay.log.header.seeds["episodes"], tmp)
    task.close()
    replay.assert_consumed()
    same = tmp.read_bytes() == log.with_suffix(".csv").read_bytes()
    tmp.unlink()
    if not same:
        raise RuntimeError(f"{log}: the replay differs from the recorded results")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=ROOT / "participants" / "logs",
                    help="folder for the key logs (default participants/logs)")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    checksum = hashlib.sha256(PROTOCOL.read_bytes()).hexdigest() if PROTOCOL.exists() else "unbound"
    print(f"protocol checksum: {checksum}" + ("" if PROTOCOL.exists() else
                                             f" ({PROTOCOL.relative_to(ROOT)} does not exist yet)"))
    t0 = time.monotonic()
    for pid, cfg in PILOT.items():
        for task_name in TASKS:
            check_replay(record(args.out, pid, task_name, cfg), task_name)
    print(f"all logs replay to their results ({time.monotonic() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
