"""Screenshots of the default blueprint in the real viewer (headless) -> docs/img/.

Opens a recording (a real session's, e.g. a pilot participant's, or by default a short demo
session, see bench/recording_cost.py) in `rerun --headless` (needs Vulkan; Debian: `apt-get
install -y mesa-vulkan-drivers`), checks that every view of every task's tab is displayed, draws
something and reports no problem, and saves each task's tab at its last step: the `--task` tab
(fetch_tool) as the README's picture, `rerun_blueprint.png`, every other one as `rerun_<task>.png`.

    .venv/bin/python tools/viewer_screenshot.py [--rrd recordings/pilot/P01.rrd] [--out-dir docs/img]
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "bench"))  # the demo session is the one bench/recording_cost.py times

from recording_cost import demo_session  # noqa: E402

from study.recording.viewer import viewer_check  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out-dir", type=Path, default=REPO / "docs/img", help="folder for the PNGs")
    ap.add_argument("--task", default="fetch_tool", help="the tab that is also saved as rerun_blueprint.png")
    ap.add_argument("--rrd", type=Path, default=None,
                    help="a real session recording to open (e.g. recordings/pilot/P01.rrd); default: a short demo session")
    args = ap.parse_args()
    args.out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "P01.rrd"
        if args.rrd:
            shutil.copy(args.rrd, path)
        else:
            demo_session(path, episodes=2)
        reports = viewer_check(path, screenshot_dir=tmp)
        failed = {v: r for v, r in reports.items() if r}
        saved = []
        for shot in sorted(Path(tmp).glob("*.png")):
            saved.append(args.out_dir / ("rerun_blueprint.png" if shot.stem == args.task else f"rerun_{shot.stem}.png"))
            shutil.copy(shot, saved[-1])
    print(f"{len(reports)} views, {len(failed)} reported problems; screenshots: {', '.join(map(str, saved))}")
    for v, r in failed.items():
        print(f"  {v}: {r}")
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
