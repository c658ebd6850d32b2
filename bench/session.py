"""Wall time of the pilot study session and the share Rerun logging takes of it (SPEC §8:
<= 2 min with models trained, Rerun <= 15%).

    .venv/bin/python bench/session.py [--protocol protocols/pilot.toml] [--jobs 2]

Runs the whole protocol afresh into a temporary folder on the shipped models (models/pilot;
`--models DIR` for another set), then prints the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

os.environ.setdefault("MUJOCO_GL", "egl")

from study.session.runner import run_study  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--protocol", default="protocols/pilot.toml", help="protocol to run (default pilot)")
    ap.add_argument("--jobs", type=int, default=2, help="parallel participants (default 2)")
    ap.add_argument("--models", default="models/pilot", help="models folder (default models/pilot)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        out = run_study(args.protocol, os.path.join(tmp, "study"), jobs=args.jobs, fresh=True, report=True,
                        checkpoints=args.models)
        total = time.perf_counter() - t0
        timing = json.loads((out / "timing.json").read_text())
    share = 100 * timing["rerun_s"] / timing["participant_work_s"]
    print(f"\npilot session: {timing['participants_run']} participants, jobs={args.jobs}")
    print(f"  session wall time (participants):  {timing['wall_s']:.1f} s   (target <= 120 s)")
    print(f"  with manifest, results and report: {total:.1f} s")
    print(f"  Rerun logging: {timing['rerun_s']:.1f} s of {timing['participant_work_s']:.1f} s "
          f"participant work = {share:.1f}%   (target <= 15%)")


if __name__ == "__main__":
    main()
