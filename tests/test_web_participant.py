"""A person in a browser (docs/PARTICIPANTS.md), driven in Debian's Chromium by playwright: a
one-episode session (consent, instructions, practice, the episode, debrief) completed by clicking
and by keyboard alone, each then replayed from its key log (`kind = "keylog"`) to byte-identical
results; a reload mid-episode and a second tab lose and duplicate nothing; a request without the
token is refused and nothing listens beyond loopback by default.

Needs Chromium (`apt-get install -y chromium`) and playwright (the `test` extra), which drives
that browser: nothing is downloaded.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import threading
from pathlib import Path

import psutil
import pytest

from participants.keylog import read_keylog
from study.session.runner import run_study

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models" / "pilot"  # the shipped models
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
WAIT_MS = 90_000  # a screen comes within this (models load first; a loaded 2-core box)
PROTOCOL = """[study]
id = "webtest"
seed = 7
tasks = ["fetch_tool"]
methods = ["leapt_gru", "baseline_d"]
episodes_per_task = 1
particles = 8
record = "beliefs"

[[participants]]
id = "W01"
seed = 3
"""
WEB = 'kind = "web"\nconsent = true\nport = 0\n'
REPLAY = 'kind = "keylog"\nkeylogs = {{ fetch_tool = "{log}" }}\nrecorded_under = "web.toml"\n'
# the screen the page shows once it can be acted on, or false: a question once its view is painted
# (the answer clock runs), a page with a continue button, or a last page
NEXT_SCREEN = """(last) => {
  const b = document.body.dataset, id = b.screen;
  if (!id || id === last) return false;
  if (b.page === "question") return b.ready === id ? id : false;
  if (["consent", "instructions", "between"].includes(b.page)) return document.querySelector("#continue").hidden ? false : id;
  return ["debrief", "refused", "superseded"].includes(b.page) ? id : false;
}"""

pytestmark = pytest.mark.skipif(not Path(CHROMIUM).exists(),
                                reason="no Chromium for the web participant tests; apt-get install -y chromium")


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is missing; pip install -e '.[test]'")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        yield b
        b.close()


def new_page(browser):
    # the page's CSP forbids eval, which playwright's waits use; the page itself never needs it
    return browser.new_context(bypass_csp=True).new_page()


SAVED = """(id) => document.querySelector("#q-status").textContent.includes("Saved")
  || document.body.dataset.screen !== id"""


def saved(page, screen: str) -> None:
    """Wait until the page says the answer to `screen` is saved (or has moved on: the next page may
    come before the answer's request returns)."""
    page.wait_for_function(SAVED, arg=screen, timeout=120_000)


def start(cmd: list[str]) -> tuple[subprocess.Popen, str, list[str]]:
    """A `leapt-study` command serving a page; it, its address and its output so far."""
    env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "study.cli", *cmd], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=env)
    assert proc.stdout is not None
    lines: list[str] = []
    for line in proc.stdout:
        lines.append(line)
        if m := re.search(r"(http://127\.0\.0\.1:\d+/\S*)", line):
            threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True).start()
            return proc, m.group(1), lines
    raise AssertionError(f"no address printed (exit {proc.wait()}):\n{''.join(lines)}")


def web_session(tmp_path: Path) -> tuple[subprocess.Popen, str, Path]:
    (tmp_path / "web.toml").write_text(PROTOCOL + WEB)
    out = tmp_path / "out"
    proc, url, _ = start(["run", str(tmp_path / "web.toml"), "--out", str(out), "--jobs", "1", "--no-report",
                          "--models", str(MODELS)])
    return proc, url, out


def next_screen(page, last: str | None) -> str:
    return page.wait_for_function(NEXT_SCREEN, arg=last, timeout=WAIT_MS).json_value()


def finish(proc: subprocess.Popen) -> None:
    try:
        assert proc.wait(120) == 0
    finally:
        proc.kill()


def replay_matches(tmp_path: Path, out: Path) -> list:
    """Replay the web participant's key log as `kind = "keylog"`: results.csv and trials.csv must
    be byte-identical to the live session's; returns the log's answers."""
    log = out / "keylogs" / "W01_fetch_tool.jsonl"
    (tmp_path / "replay.toml").write_text(PROTOCOL + REPLAY.format(log=log))
    again = run_study(tmp_path / "replay.toml", tmp_path / "replayed", jobs=1, report=False, checkpoints=MODELS)
    for name in ("results.csv", "trials.csv"):
        assert (again / name).read_bytes() == (out / name).read_bytes(), name
    trials = (out / "trials.csv").read_text().splitlines()
    assert sum(r.endswith(",True") for r in trials) >= 1  # the practice exchanges, marked
    assert ",-1," not in (out / "results.csv").read_text()  # and none of them analysed
    return read_keylog(log).answers


def test_a_session_completed_by_clicking_replays_to_identical_results(browser, tmp_path):
    proc, url, out = web_session(tmp_path)
    page = new_page(browser)
    try:
        page.goto(url)
        last, answered, seen = None, 0, []
        while (last := next_screen(page, last)) != "debrief":
            kind = page.evaluate("document.body.dataset.page")
            seen.append(kind)
            if kind == "consent":
                assert page.is_disabled("#continue")  # not before the box is ticked
                page.check("#consent")
            if kind == "question":
                assert page.eval_on_selector("#view", "i => i.naturalWidth") >= 320
                assert page.inner_text("#progress").startswith("W01 - Fetch-Tool: ")
                assert page.is_visible("#practice") == ("/-1/" in last)
                if seen[-2:-1] == ["question"]:  # what came of the last answer
                    assert "You answered:" in page.inner_text("#q-outcome")
                page.locator("#options button").nth(1).click()
                saved(page, last)
                answered += 1
            else:
                page.click("#continue")
        assert seen[:2] == ["consent", "instructions"] and "between" in seen
        assert "Thank you" in page.inner_text("main")
        finish(proc)
    finally:
        proc.kill()
    answers = replay_matches(tmp_path, out)
    assert len(answers) == answered and {e.via for e in answers} == {"click"}
    assert any(e.practice for e in answers) and all(e.server_rt >= e.rt > 0 for e in answers)
    assert json.loads((out / "keylogs" / "W01.consent.json").read_text())["consented"] is True


def test_a_session_completed_by_keyboard_alone_replays_to_identical_results(browser, tmp_path):
    proc, url, out = web_session(tmp_path)
    page = new_page(browser)
    focused = lambda: page.evaluate("document.activeElement.id || document.activeElement.dataset.key")  # noqa: E731
    try:
        page.goto(url)
        last, answered = None, 0
        while (last := next_screen(page, last)) != "debrief":
            kind = page.evaluate("document.body.dataset.page")
            if kind == "question":
                keys = page.eval_on_selector_all("#options button", "bs => bs.map(b => b.dataset.key)")
                if answered == 0:
                    page.keyboard.press("z")  # not an answer: said so, nothing sent
                    assert "not an answer here" in page.inner_text("#q-status")
                    page.keyboard.press("Tab")  # onto the first answer; Enter presses it
                    assert focused() == keys[0]
                    page.keyboard.press("Enter")
                else:
                    page.keyboard.press(keys[2 % len(keys)])
                saved(page, last)
                answered += 1
                continue
            if kind == "consent":
                page.keyboard.press("Tab")
                assert focused() == "consent"
                page.keyboard.press("Space")
            page.keyboard.press("Tab")
            assert focused() == "continue"
            page.keyboard.press("Enter")
        finish(proc)
    finally:
        proc.kill()
    answers = replay_matches(tmp_path, out)
    assert len(answers) == answered and {e.via for e in answers} == {"key"}  # Enter on a button too
    assert answers[0].key == "n"  # the first answer, pressed with Enter
    assert "z" not in {e.key for e in read_keylog(out / "keylogs" / "W01_fetch_tool.jsonl").events}


def test_a_reload_and_a_second_tab_lose_and_duplicate_nothing(browser, tmp_path):
    proc, url, out = web_session(tmp_path)
    page, other = new_page(browser), new_page(browser)
    try:
        page.goto(url)
        last = next_screen(page, None)  # the consent
        page.check("#consent")
        page.click("#continue")
        last = next_screen(page, last)  # the instructions
        page.click("#continue")
        first = next_screen(page, last)
        page.locator("#options button").nth(1).click()
        saved(page, first)
        second = next_screen(page, first)
        page.reload()  # mid-episode: the same question comes back, unanswered
        assert next_screen(page, None) == second
        again = page.evaluate("""async (id) => (await fetch("/api/answer", {method: "POST",
            headers: {"Content-Type": "application/json"}, body: JSON.stringify({tab: sessionStorage.getItem("leapt-tab"),
            step_id: id, key: "n", via: "click", client_rt: 0.3})})).json()""", first)
        assert again == {"status": "saved", "first": False}  # the first answer stands
        other.goto(url)  # a second tab is refused while the first holds the page
        assert next_screen(other, None) == "refused"
        assert "already open in another tab" in other.inner_text("main")
        page.close()  # the participant closes the tab and comes back in another
        other.reload()
        last = next_screen(other, None)
        assert last == second
        while last != "debrief":
            if other.evaluate("document.body.dataset.page") == "question":
                other.locator("#options button").nth(1).click()
            else:
                other.click("#continue")
            last = next_screen(other, last)
        finish(proc)
    finally:
        proc.kill()
    answers = read_keylog(out / "keylogs" / "W01_fetch_tool.jsonl").answers
    steps = [(e.episode, e.step) for e in answers]
    assert len(steps) == len(set(steps)) and f"fetch_tool/{answers[0].episode}/{answers[0].step}" == first
    assert answers[0].key != "n"  # the first answer stands, not the one sent again after the reload
    trials = (out / "trials.csv").read_text().splitlines()[1:]
    assert [tuple(r.split(",")[5:7]) for r in trials] == [(str(e), str(s)) for e, s in steps]  # one row each


def _listening(pid: int) -> list[str]:
    return [c.laddr.ip for c in psutil.Process(pid).net_connections(kind="inet") if c.status == psutil.CONN_LISTEN]


def test_without_the_token_a_request_is_refused_and_nothing_listens_beyond_loopback(browser, tmp_path):
    base = ["record", "--task", "fetch_tool", "--participant", "W09", "--episodes", "1", "--web", "--port", "0"]
    proc, url, _ = start([*base, "--out", str(tmp_path / "a.jsonl")])
    try:
        assert "token" not in url and _listening(proc.pid) == ["127.0.0.1"]  # the default: loopback only
    finally:
        proc.kill()
    proc, url, _ = start([*base, "--out", str(tmp_path / "b.jsonl"), "--host", "127.0.0.1", "--token", "tok-12345678"])
    page = new_page(browser)
    try:
        bare = url.split("?")[0]
        assert url.endswith("?token=tok-12345678") and page.goto(bare).status == 403
        assert "access token" in page.inner_text("body")
        assert page.goto(url).status == 200
        assert next_screen(page, None).startswith("instructions/")  # the page works with it
        status = page.evaluate("""async (u) => (await fetch(u + "api/events?tab=tab-00000000")).status""", bare)
        assert status == 403  # its requests without the token too
    finally:
        proc.kill()
