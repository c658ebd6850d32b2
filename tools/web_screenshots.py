"""Screenshots of every page a web participant sees -> docs/img/web_*.png (docs/PARTICIPANTS.md).

Runs a real session (`leapt-study run` on a small web protocol: Fetch-Tool and Table-Assembly, one
episode each, the shipped models) in a temporary folder and walks through it in Debian's Chromium
(`apt-get install -y chromium`) with playwright, answering what the seat shows, and saves each
kind of page once: consent, instructions, a practice question, a question with what the robot did,
the page between episodes, Table-Assembly's eight answers, the debrief, and the page a second tab
gets.

    .venv/bin/python tools/web_screenshots.py [--out-dir docs/img]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"
PROTOCOL = """[study]
id = "web_screens"
seed = 7
tasks = ["fetch_tool", "table_assembly"]
methods = ["leapt_gru", "baseline_d"]
episodes_per_task = 1
particles = 8
counterbalance = "none"
record = "none"

[[participants]]
id = "W01"
kind = "web"
seed = 3
consent = true
port = 0
"""
NEXT = """(last) => {
  const b = document.body.dataset, id = b.screen;
  if (!id || id === last) return false;
  if (b.page === "question") return b.ready === id ? id : false;
  return ["consent", "instructions", "between", "debrief"].includes(b.page) ? id : false;
}"""


SAVED = """(id) => document.querySelector("#q-status").textContent.includes("Saved")
  || document.body.dataset.screen !== id"""


def saved(page, screen: str) -> None:
    """Wait until the page says the answer to `screen` is saved (or has moved on: the next page may
    come before the answer's request returns)."""
    page.wait_for_function(SAVED, arg=screen, timeout=120_000)


def start(folder: Path) -> tuple[subprocess.Popen, str]:
    (folder / "web.toml").write_text(PROTOCOL)
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "study.cli", "run", str(folder / "web.toml"), "--out",
                             str(folder / "out"), "--jobs", "1", "--no-report", "--models", str(REPO / "models/pilot")],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    assert proc.stdout is not None
    for line in proc.stdout:
        if m := re.search(r"(http://127\.0\.0\.1:\d+/)", line):
            threading.Thread(target=proc.stdout.read, daemon=True).start()
            return proc, m.group(1)
    raise SystemExit(f"the session printed no address (exit {proc.wait()})")


def shot(page, out_dir: Path, name: str, taken: set[str]) -> None:
    if name not in taken:
        page.mouse.move(0, 0)  # no hover state in the picture
        page.screenshot(path=str(out_dir / f"web_{name}.png"), full_page=True)
        taken.add(name)
        print(f"docs/img/web_{name}.png")


def walk(browser, url: str, out_dir: Path) -> None:
    """Answer the whole session, saving the first page of each kind."""
    page = browser.new_context(viewport={"width": 1100, "height": 720}, bypass_csp=True).new_page()
    page.goto(url)
    last, taken = None, set()
    while True:
        last = page.wait_for_function(NEXT, arg=last, timeout=120_000).json_value()
        kind = page.evaluate("document.body.dataset.page")
        if kind == "question":
            if "/-1/" in last:
                name = "practice"
            elif "table_assembly" in last:
                name = "eight_answers"
            else:  # a Fetch-Tool question after an answer: what the robot did is above it
                name = "question" if page.inner_text("#q-outcome") else None
            if name:
                shot(page, out_dir, name, taken)
            page.locator("#options button").nth(1).click()
            saved(page, last)
            continue
        if kind == "consent":
            page.check("#consent")
        shot(page, out_dir, kind, taken)
        if kind == "debrief":
            break
        if kind == "between" and "second_tab" not in taken:
            second_tab(browser, url, out_dir, taken)
        page.click("#continue")


def second_tab(browser, url: str, out_dir: Path, taken: set[str]) -> None:
    """What another tab gets while the first holds the page."""
    other = browser.new_context(viewport={"width": 1100, "height": 420}).new_page()
    other.goto(url)
    other.wait_for_selector("body[data-page=refused]")
    shot(other, out_dir, "second_tab", taken)
    other.context.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out-dir", type=Path, default=REPO / "docs/img", help="folder for the PNGs")
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    args.out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as p:
        proc, url = start(Path(tmp))
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=["--no-sandbox", "--disable-gpu"])
        try:
            walk(browser, url, args.out_dir)
            if proc.wait(120) != 0:
                raise SystemExit("the session failed")
        finally:
            browser.close()
            proc.kill()


if __name__ == "__main__":
    main()
