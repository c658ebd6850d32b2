"""Screenshot of the default blueprint in the real viewer (headless) -> docs/img/rerun_blueprint.png.

Writes a plausible short session (see bench/recording_cost.py), opens it in `rerun --headless`
(needs Vulkan; Debian: `apt-get install -y mesa-vulkan-drivers`), checks that no view failed to
visualise, and saves the fetch_tool tab.

    .venv/bin/python bench/viewer_screenshot.py [--rrd recordings/pilot/P01.rrd] [--out docs/img/rerun_blueprint.png]
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

from recording_cost import demo_session  # bench/ is on sys.path when run as a script

from study.recording.viewer import viewer_check

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / "docs/img/rerun_blueprint.png", help="PNG to write")
    ap.add_argument("--task", default="fetch_tool", help="which task's tab to save")
    ap.add_argument("--rrd", type=Path, default=None,
                    help="a real session recording to open (e.g. recordings/pilot/P01.rrd); default: a short demo session")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "P01.rrd"
        if args.rrd:
            shutil.copy(args.rrd, path)
        else:
            demo_session(path, episodes=1)
        reports = viewer_check(path, screenshot_dir=tmp)
        failed = {v: r for v, r in reports.items() if r}
        args.out.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(Path(tmp) / f"{args.task}.png", args.out)
    print(f"{len(reports)} views, {len(failed)} reported problems; screenshot: {args.out}")
    for v, r in failed.items():
        print(f"  {v}: {r}")
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
