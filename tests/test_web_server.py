"""The web participant's server without a browser: one answer per step id, one tab at a time,
the Host check on loopback, the token, a restart that resumes at the first unanswered step, and
the protocol's `kind = "web"` and `recorded_under` entries (docs/PARTICIPANTS.md)."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from participants.keylog import read_keylog
from participants.web.board import Board
from participants.web.server import WebServer, is_loopback, is_unspecified
from study.errors import UserError
from study.session.protocol.load import load_protocol

ROOT = Path(__file__).resolve().parents[1]
OPTIONS = [{"key": "b", "label": "brown"}, {"key": "w", "label": "white"}]


def question(step_id: str) -> dict:
    return {"page": "question", "step_id": step_id, "options": OPTIONS}


def test_the_board_takes_one_answer_per_step_and_one_tab_at_a_time():
    board = Board()
    first = board.connect("tab-aaaaaaaa")
    assert first is not None and board.connect("tab-bbbbbbbb") is None  # a second tab is refused
    got: list = []
    asking = threading.Thread(target=lambda: got.append(board.ask(question("t/0/1"))))
    asking.start()
    while (board.current(first) or (0, {}))[1].get("step_id") != "t/0/1":
        time.sleep(0.01)
    assert board.submit("tab-bbbbbbbb", "t/0/1", "b", "click", 1.0) == "not_yours"
    assert board.submit("tab-aaaaaaaa", "t/0/2", "b", "click", 1.0) == "stale"
    assert board.submit("tab-aaaaaaaa", "t/0/1", "q", "click", 1.0) == "bad_key"
    assert board.submit("tab-aaaaaaaa", "t/0/1", "b", "click", float("nan")) == "bad_rt"
    assert board.submit("tab-aaaaaaaa", "t/0/1", "w", "key", 0.75) == "accepted"
    assert board.submit("tab-aaaaaaaa", "t/0/1", "b", "click", 2.0) == "duplicate"  # never twice
    asking.join(5)
    answer, server_rt = got[0]
    assert (answer.key, answer.via, answer.client_rt) == ("w", "key", 0.75) and server_rt >= 0
    # the same tab again (a reload) takes over: the old connection is superseded
    again = board.connect("tab-aaaaaaaa")
    assert again is not None and board.current(first) is None and board.current(again) is not None
    board.disconnect("tab-aaaaaaaa", first)  # the old connection's end frees nothing
    assert board.connect("tab-bbbbbbbb") is None
    board.disconnect("tab-aaaaaaaa", again)  # the tab closed: another may come back
    assert board.connect("tab-bbbbbbbb") is not None
    board.answered_before(["t/0/2"])  # a step a resumed log answered before a restart
    assert board.submit("tab-bbbbbbbb", "t/0/2", "b", "click", 1.0) == "duplicate"


def _get(url: str, **headers: str) -> tuple[int, str]:
    try:
        with urllib.request.urlopen(urllib.request.Request(url, headers=headers), timeout=10) as r:
            return r.status, r.read().decode()
    except urllib.error.HTTPError as err:
        return err.code, err.read().decode()


def test_the_token_guards_every_request_and_another_host_is_refused():
    server = WebServer(Board(), "127.0.0.1", 0, token="s3cret-token")
    base = f"http://127.0.0.1:{server.port}"
    try:
        assert server.url == f"{base}/?token=s3cret-token"
        for path in ("/", "/static/app.js", "/api/events?tab=tab-aaaaaaaa"):
            code, text = _get(base + path)
            assert code == 403 and "access token" in text, path
        assert _get(base + "/?token=wrong")[0] == 403
        code, page = _get(server.url)
        assert code == 200 and "/static/app.js?token=s3cret-token" in page  # assets carry it too
        assert _get(base + "/static/style.css", **{"X-Leapt-Token": "s3cret-token"})[0] == 200
        code, text = _get(server.url, Host="attacker.example:80")  # DNS rebinding onto loopback
        assert code == 403 and "127.0.0.1" in text
    finally:
        server.close()


def _sse(url: str, screens: list[dict], stop: threading.Event) -> None:
    with urllib.request.urlopen(url, timeout=60) as r:
        while not stop.is_set():
            line = r.readline().decode()
            if not line:
                return
            if line.startswith("data: "):
                screens.append(json.loads(line[6:]))


def _post(base: str, path: str, body: dict) -> dict:
    req = urllib.request.Request(base + path, data=json.dumps(body).encode(),
                                 headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            return json.loads(r.read())
    except urllib.error.HTTPError as err:
        return json.loads(err.read())


class Page:
    """A page without a browser: the event stream in a thread, answers and continues as posts."""

    def __init__(self, base: str, tab: str = "tab-test-0001") -> None:
        self.base, self.tab, self.screens, self.stop = base, tab, [], threading.Event()
        self.thread = threading.Thread(target=_sse, args=(f"{base}/api/events?tab={tab}", self.screens, self.stop),
                                       daemon=True)
        self.thread.start()

    def next(self, page: str, after: int = 0, timeout: float = 90) -> dict:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for s in self.screens[after:]:
                if s["page"] == page and not s.get("saved"):
                    return s
            time.sleep(0.05)
        raise AssertionError(f"no {page} page came; screens: {[s['page'] for s in self.screens]}")

    def answer(self, screen: dict, key: str | None = None) -> dict:
        key = key or screen["options"][1]["key"]
        return _post(self.base, "/api/answer", {"tab": self.tab, "step_id": screen["step_id"], "key": key,
                                                 "via": "click", "client_rt": 0.5})

    def proceed(self, screen: dict) -> dict:
        return _post(self.base, "/api/continue", {"tab": self.tab, "gate": screen["gate"], "consent": True})


def _record(out: Path, *extra: str) -> tuple[subprocess.Popen, str]:
    env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "study.cli", "record", "--task", "fetch_tool", "--participant",
                             "W07", "--out", str(out), "--episodes", "2", "--seed", "4", "--web", "--port", "0",
                             *extra], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    assert proc.stdout is not None
    for line in proc.stdout:
        if m := re.search(r"(http://127\.0\.0\.1:\d+)/", line):
            threading.Thread(target=proc.stdout.read, daemon=True).start()  # keep the pipe drained
            return proc, m.group(1)
    raise AssertionError(f"record --web printed no address (exit {proc.wait()})")


def test_a_restarted_server_resumes_at_the_first_unanswered_step(tmp_path):
    log = tmp_path / "W07.jsonl"
    proc, base = _record(log)
    try:
        page = Page(base)
        page.proceed(page.next("instructions"))
        first = page.next("question")
        assert first["practice"] and first["step_id"] == "fetch_tool/-1/1"
        assert page.answer(first)["status"] == "saved"
        second = page.next("question", after=page.screens.index(first) + 1)
        assert page.answer(second)["status"] == "saved"
        page.next("between")
        proc.send_signal(signal.SIGKILL)  # the power goes: no clean stop at all
        proc.wait(30)
    finally:
        proc.kill()
    answered = [(e.episode, e.step) for e in read_keylog(log, tolerate_truncation=True).answers]
    assert answered == [(-1, 1), (-1, 2)]
    proc, base = _record(log, "--resume")
    try:
        page = Page(base, tab="tab-test-0002")  # a new tab after the restart
        back = page.next("between")  # where it stopped (no instructions again: they were seen)
        assert back["gate"] == "after/fetch_tool/-1" and page.proceed(back)["status"] == "passed"
        screen = page.next("question")
        assert screen["step_id"] == "fetch_tool/0/1" and not screen["practice"]
        late = _post(base, "/api/answer", {"tab": page.tab, "step_id": "fetch_tool/-1/2", "key": "c",
                                           "via": "click", "client_rt": 0.4})
        assert late["status"] == "saved" and late["first"] is False  # answered before the restart
        n = len(page.screens)
        while screen["page"] != "debrief":
            if screen["page"] == "question":
                assert page.answer(screen)["status"] == "saved"
            else:
                page.proceed(screen)
            while len(page.screens) <= n or page.screens[-1].get("saved"):
                time.sleep(0.05)
            n, screen = len(page.screens), page.screens[-1]
        assert proc.wait(60) == 0
    finally:
        proc.kill()
    log_ = read_keylog(log)
    steps = [(e.episode, e.step) for e in log_.answers]
    assert steps[:2] == [(-1, 1), (-1, 2)] and len(steps) == len(set(steps))  # none lost, none twice
    assert {e for e, _ in steps} == {-1, 0, 1} and log_.header.device == "web"
    rows = log.with_suffix(".csv").read_text().splitlines()
    assert len(rows) - 1 == len({tuple(r.split(",")[2:4]) for r in rows[1:]})  # each step's row once


def _protocol(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "p.toml"
    path.write_text('[study]\nid = "w"\ntasks = ["fetch_tool"]\nmethods = ["leapt_gru", "baseline_d"]\n'
                    f'episodes_per_task = 1\n\n[[participants]]\nid = "W01"\nseed = 1\n{text}')
    return path


@pytest.mark.parametrize(("entry", "words"), [
    ('kind = "web"\nhost = "lab-pc"\n', ["participants[0].host", "IP address"]),
    ('kind = "web"\nconsent = ""\n', ["participants[0].consent", "empty"]),
    ('kind = "web"\ninstructions = { table_assembly = "x" }\n', ["instructions.table_assembly", "not a task"]),
    ('kind = "web"\nparams = { error_rate = 0.1 }\n', ["participants[0].params", "scripted"]),
    ('kind = "keylog"\nkeylogs = { fetch_tool = "k.jsonl" }\nrecorded_under = "none.toml"\n',
     ["recorded_under", "does not exist"]),
])
def test_a_bad_web_entry_is_one_sentence_naming_the_key(tmp_path, entry, words):
    (tmp_path / "k.jsonl").write_text("{}\n")
    with pytest.raises(UserError) as info:
        load_protocol(_protocol(tmp_path, entry))
    for w in words:
        assert w in str(info.value)


def test_web_options_and_the_jobs_rule(tmp_path):
    from study.session.enrolment import check_web_jobs

    p = load_protocol(_protocol(tmp_path, 'kind = "web"\nconsent = true\npractice = false\nport = 0\n'))
    web = p.participants[0].web
    assert web is not None and web.consent and not web.practice and web.port == 0 and web.host == "127.0.0.1"
    check_web_jobs(p, 1, "local")
    with pytest.raises(UserError, match="--jobs 1"):
        check_web_jobs(p, 2, "local")


@pytest.mark.parametrize("host, loopback, unspecified", [
    ("127.0.0.1", True, False), ("localhost", True, False), ("::1", True, False), ("[::1]", True, False),
    ("0.0.0.0", False, True), ("::", False, True), ("[::]", False, True),
    ("192.0.2.7", False, False), ("lab-tablet.local", False, False)])
def test_which_addresses_are_loopback_and_which_every_interface(host, loopback, unspecified):
    """Loopback needs no token; every other address does, and an any-interface one is shown to the
    person as this machine's name (a browser cannot open 0.0.0.0)."""
    assert is_loopback(host) is loopback and is_unspecified(host) is unspecified
