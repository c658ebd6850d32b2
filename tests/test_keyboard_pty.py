"""The live keyboard participant, driven through a pseudo-terminal, and the replay of its key log."""

from __future__ import annotations

import io
import re
import sys
import textwrap
from pathlib import Path

import cv2
import numpy as np
import pexpect
import pytest

from participants.base import AnswerOption, Participant, QueryPrompt, Response
from participants.keyboard import KeyboardParticipant, KeyReader
from participants.keylog import KeyLogHeader, KeyLogWriter, read_keylog
from participants.replay import ReplayParticipant
from study.cli import main as cli_main
from study.session.dialogue import run_episodes, session_episode_seed
from study.tasks import make_policy, make_task

ROOT = Path(__file__).resolve().parents[1]
PROMPT_RE = re.compile(r"\[episode (\d+) step (\d+)\] Robot asks \((\w+)\)[^\n]*\n"
                       r"(?:[^\n]*your view[^\n]*\n)?((?:  \[[^\n]*\n)+)key> ")  # the key map: rows
REFUSED_RE = re.compile(r"'(.)' is not an answer here\. Press one of:\r?\n((?:  \[[^\n]*\n)+)key> ")
KEY_RE = re.compile(r"\[(\S)\] ([^\[\r\n]+?)\s*(?=\[|$)")

OPTIONS = (AnswerOption("nothing", "nothing", "n"), AnswerOption("colour:brown", "brown", "b"),
           AnswerOption("colour:white", "white", "w"))


def spawn(args: list[str], cwd: Path) -> pexpect.spawn:
    return pexpect.spawn(sys.executable, args, cwd=str(cwd), encoding="utf-8", timeout=30,
                         env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT), "TERM": "dumb"})


def keys_of(key_map_line: str) -> list[str]:
    return [k for k, _ in KEY_RE.findall(key_map_line.strip())]


class PtyDriver(Participant):
    """Plays the person at the pty, in lockstep with its own copy of the world (same seeds).

    Fetch-Tool: any key of the printed map. Table-Assembly: the honest key or "cannot see" (an
    answer no hole position fits is outside what this test is about).
    """

    participant_id = "P77"

    def __init__(self, child: pexpect.spawn, task_name: str) -> None:
        self.child, self.task_name = child, task_name
        self.rng = np.random.default_rng(0)
        self.answered = self.refused = 0

    def answer(self, prompt: QueryPrompt) -> Response:
        self.child.expect(PROMPT_RE)
        ep, st, query, key_line = self.child.match.groups()
        assert (int(ep), int(st), query) == (prompt.episode, prompt.step, prompt.query)
        keys = keys_of(key_line)
        assert keys == [o.key for o in prompt.options]
        if self.answered in (0, 3):  # a slip of the finger: refused, key map shown again
            self.child.send("z")
            self.child.expect(REFUSED_RE)
            assert self.child.match.group(1) == "z"
            assert keys_of(self.child.match.group(2)) == keys
            self.refused += 1
        if self.task_name == "fetch_tool":
            key = keys[int(self.rng.integers(len(keys)))]
        else:
            honest = prompt.option(prompt.honest_answer).key
            key = honest if self.rng.random() < 0.8 else "x"
        self.child.send(key)  # one key, no Enter: cbreak mode
        self.answered += 1
        opt = prompt.option_for_key(key)
        assert opt is not None
        return Response(opt.symbol, 0.0)


@pytest.mark.parametrize("task_name", ["fetch_tool", "table_assembly"])
def test_live_session_through_a_pty_replays_to_identical_results(tmp_path, task_name):
    log = tmp_path / "P77.jsonl"
    child = spawn(["-m", "study.cli", "record", "--task", task_name, "--participant", "P77",
                   "--out", str(log), "--episodes", "2", "--seed", "5"], ROOT)
    mirror = make_task(task_name)
    driver = PtyDriver(child, task_name)
    mirror_rows = run_episodes(mirror, make_policy(mirror), driver,
                               [session_episode_seed(5, e) for e in range(2)])
    mirror.close()
    child.expect(pexpect.EOF)
    child.close()
    assert child.exitstatus == 0, child.before
    answered, refused = driver.answered, driver.refused
    assert answered >= 2 and refused >= 1
    csv = log.with_suffix(".csv")
    assert log.with_suffix(".png").exists()
    kl = read_keylog(log)
    assert len(kl.answers) == answered and len(kl.events) == answered + refused
    assert kl.header.task == task_name and kl.header.participant == "P77"
    assert kl.header.protocol_checksum == "unbound"
    assert [e.symbol for e in kl.answers] == [r["answer"] for r in mirror_rows if r["query"] != "none"]

    replay = ReplayParticipant(log, task=task_name)
    task = make_task(task_name)
    replayed = tmp_path / "replayed.csv"
    run_episodes(task, make_policy(task), replay, kl.header.seeds["episodes"], replayed)
    task.close()
    replay.assert_consumed()
    assert replayed.read_bytes() == csv.read_bytes()
    assert csv.read_text().count("\n") > answered  # rows for every step, not only the answers


def test_invalid_key_is_refused_with_the_key_map_shown_again(tmp_path):
    script = textwrap.dedent(f"""
        from participants.base import AnswerOption, Participant, QueryPrompt, Response
        from participants.keyboard import KeyboardParticipant
        from participants.keylog import KeyLogHeader, KeyLogWriter
        opts = (AnswerOption("nothing", "nothing", "n"), AnswerOption("colour:brown", "brown", "b"))
        w = KeyLogWriter({str(tmp_path / "k.jsonl")!r}, KeyLogHeader(task="fetch_tool", participant="P1"))
        p = KeyboardParticipant("P1", keylog=w)
        r = p.answer(QueryPrompt("fetch_tool", 0, 1, "colour", "What colour?", opts, "colour:brown"))
        p.close()
        print("ANSWER", r.symbol)
    """)
    child = spawn(["-c", script], tmp_path)
    child.expect(r"\[n\] nothing   \[b\] brown\r\nkey> ")
    child.send("q")
    child.expect(r"'q' is not an answer here\. Press one of:\r\n  \[n\] nothing   \[b\] brown\r\nkey> ")
    child.send("b")
    child.expect(r"ANSWER (\S+)")
    assert child.match.group(1) == "colour:brown"
    child.expect(pexpect.EOF)
    child.close()
    assert child.exitstatus == 0
    events = read_keylog(tmp_path / "k.jsonl").events
    assert [(e.key, e.symbol) for e in events] == [("q", None), ("b", "colour:brown")]
    assert events[1].rt is not None and events[1].rt >= 0


def test_line_input_fallback_view_png_and_hook(tmp_path):
    frame = np.zeros((64, 64, 3), np.uint8)
    frame[..., 0] = 200  # red in RGB
    seen: list[QueryPrompt] = []
    out = io.StringIO()
    w = KeyLogWriter(tmp_path / "k.jsonl", KeyLogHeader(task="fetch_tool", participant="P1"))
    p = KeyboardParticipant("P1", keylog=w, view_path=tmp_path / "view.png", on_prompt=seen.append,
                            reader=KeyReader(io.StringIO("zz\nw\n")), out=out)
    assert not p.reader.is_tty
    pr = QueryPrompt("fetch_tool", 2, 3, "colour", "What colour?", OPTIONS, "colour:brown", frame)
    assert p.answer(pr).symbol == "colour:white"
    p.close()
    assert seen == [pr]
    img = cv2.imread(str(tmp_path / "view.png"))
    # the 64-px view enlarged to 320 px (BGR on disk), a white caption band beneath with black text
    assert img.shape[1] == 320 and img.shape[0] > 320 + 40
    assert (img[:320] == (0, 0, 200)).all()
    band = img[320:]
    assert (band == 255).all(-1).mean() > 0.5 and (band < 80).all(-1).sum() > 100
    assert "'zz' is not an answer here" in out.getvalue()
    assert [e.key for e in read_keylog(tmp_path / "k.jsonl").events] == ["zz", "w"]


def test_end_of_input_is_an_error_not_a_default():
    p = KeyboardParticipant("P1", reader=KeyReader(io.StringIO("")), out=io.StringIO())
    with pytest.raises(EOFError, match="episode 0 step 1"):
        p.answer(QueryPrompt("fetch_tool", 0, 1, "colour", "?", OPTIONS, "colour:brown"))


def test_record_refuses_bad_input(tmp_path, capsys):
    assert cli_main(["record", "--task", "false_belief", "--participant", "P1",
                     "--out", str(tmp_path / "a.jsonl")]) == 2
    assert "cannot be recorded live" in capsys.readouterr().err
    (tmp_path / "b.jsonl").write_text("")
    assert cli_main(["record", "--task", "fetch_tool", "--participant", "P1",
                     "--out", str(tmp_path / "b.jsonl")]) == 2
    assert "exists" in capsys.readouterr().err
    assert cli_main(["record", "--task", "fetch_tool", "--participant", "P1", "--protocol",
                     str(tmp_path / "none.toml"), "--out", str(tmp_path / "c.jsonl")]) == 2
    assert "cannot read protocol" in capsys.readouterr().err


def test_eight_answers_in_rows_and_what_the_robot_did_is_said(tmp_path):
    task = make_task("table_assembly")
    task.reset(seed=1)
    prompt = task.prompt("where")
    task.close()
    out = io.StringIO()
    p = KeyboardParticipant("P1", reader=KeyReader(io.StringIO("a\n")), out=out)
    assert p.answer(prompt).symbol == "aligned"
    p.robot_did("idle", False)  # waiting is not worth a line
    p.robot_did("table_left", False)
    p.robot_did("fetch:brown_cabinet", True)
    shown = out.getvalue()
    rows = [line for line in shown.splitlines() if line.startswith("  [")]
    assert len(prompt.options) == 8 and len(rows) == 4 and max(map(len, rows)) <= 80
    assert [k for row in rows for k in keys_of(row)] == [o.key for o in prompt.options]  # all, in order
    assert "The robot moves the table left." in shown and "The robot fetches the brown cabinet." in shown
    assert "waits" not in shown


def test_ctrl_c_says_what_was_kept_and_resume_goes_on_at_the_next_step(tmp_path):
    log = tmp_path / "P5.jsonl"
    args = ["-m", "study.cli", "record", "--task", "fetch_tool", "--participant", "P5", "--out", str(log),
            "--episodes", "1", "--seed", "2"]
    child = spawn(args, ROOT)
    child.expect(PROMPT_RE)
    first = child.match.groups()[:2]
    child.send(keys_of(child.match.group(4))[1])
    child.expect(PROMPT_RE)
    second = child.match.groups()[:2]
    child.sendintr()
    child.expect(pexpect.EOF)
    child.close()
    said = " ".join(child.before.split())
    assert child.exitstatus == 130 and f"every answer given is kept in {log}" in said and "--resume" in said
    assert len(read_keylog(log).answers) == 1
    child = spawn([*args, "--resume"], ROOT)  # the same command, going on
    child.expect(PROMPT_RE)
    assert child.match.groups()[:2] == second != first  # the answered step is not asked again
    while True:
        child.send(keys_of(child.match.group(4))[1])
        if child.expect([PROMPT_RE, pexpect.EOF]) == 1:
            break
    child.close()
    assert child.exitstatus == 0, child.before
    steps = [(e.episode, e.step) for e in read_keylog(log).answers]
    assert steps[0] == tuple(map(int, first)) and len(steps) == len(set(steps)) >= 2
    assert (tmp_path / "P5.png").exists() and cv2.imread(str(tmp_path / "P5.png")).shape[1] >= 320
