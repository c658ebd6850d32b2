"""Render the report of a demo recordings folder in headless Chromium and save a screenshot.

    .venv/bin/python tools/report_screenshot.py [--out docs/img/report.png] [--seed 1]

Needs Debian's chromium (`apt-get install -y chromium`); the tests do not.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))  # the demo folder generator is test data

from demo_results import write_demo_results  # noqa: E402

from study.analysis.report import write_report  # noqa: E402


def chromium() -> str:
    """The Chromium binary, or exit with the install command."""
    for name in ("/usr/bin/chromium", "chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    sys.exit("chromium not found; install it with: apt-get install -y chromium")


def screenshot(page: Path, png: Path, size: str = "1200,1600") -> None:
    """Headless Chromium screenshot of a local HTML file (no network, throwaway profile)."""
    png.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as profile:
        cmd = [chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
               "--no-first-run", "--disable-background-networking", "--disable-component-update",
               "--disable-sync", f"--user-data-dir={profile}", f"--screenshot={png}",
               f"--window-size={size}", page.resolve().as_uri()]
        subprocess.run(cmd, check=True, timeout=120, capture_output=True)
    if not png.is_file() or png.stat().st_size == 0:
        sys.exit(f"chromium wrote no screenshot to {png}")


def main() -> int:
    """Build the demo folder and report, then take the screenshot."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs/img/report.png"), help="PNG to write")
    ap.add_argument("--seed", type=int, default=1, help="demo data seed")
    args = ap.parse_args()
    out = Path(args.out).resolve()
    here = Path.cwd()
    with tempfile.TemporaryDirectory() as tmp:
        os.chdir(tmp)  # relative paths, so the report shows `rerun recordings/P01.rrd`
        try:
            rec = write_demo_results("recordings", seed=args.seed)
            _, page = write_report(rec, "report")
            screenshot(page, out)
        finally:
            os.chdir(here)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
