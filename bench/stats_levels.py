"""Bounded statistics: how long `leapt-study stats` takes to refuse a within factor of 300
levels (30 subjects x 300 conditions; target <= 2 s), beside a baseline measured in the same
run: a fresh process that only imports pandas and reads the same CSV (what any look at the file
must pay). Each is the median of --repeat runs of a fresh process (interpreter start included).

    .venv/bin/python bench/stats_levels.py [--subjects 30] [--levels 300] [--repeat 5]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 2.0
BASELINE = "import sys, pandas as pd; pd.read_csv(sys.argv[1], dtype=str)"


def write_csv(path: Path, n: int, k: int) -> None:
    rng = np.random.default_rng(0)
    pd.DataFrame({"subject": np.repeat([f"s{i}" for i in range(n)], k),
                  "cond": np.tile([f"c{j:03d}" for j in range(k)], n),
                  "y": rng.normal(size=n * k)}).to_csv(path, index=False)


def timed(cmd: list[str]) -> tuple[float, int, str]:
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    return time.perf_counter() - t0, proc.returncode, proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else ""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--subjects", type=int, default=30)
    ap.add_argument("--levels", type=int, default=300)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "wide.csv"
        write_csv(path, args.subjects, args.levels)
        stats = [sys.executable, "-m", "study.cli", "stats", str(path), "--dv", "y", "--within", "cond",
                 "--subject", "subject"]
        base, refuse, said = [], [], ""
        for _ in range(args.repeat):  # interleaved, so that a load spike hits both
            base.append(timed([sys.executable, "-c", BASELINE, str(path)])[0])
            s, rc, said = timed(stats)
            assert rc == 2, f"expected the refusal (exit 2), got {rc}: {said}"
            refuse.append(s)
    b, r = statistics.median(base), statistics.median(refuse)
    print(f"{args.subjects} subjects x {args.levels} levels: refusal {r:.2f} s (median of {args.repeat}); "
          f"baseline (import pandas, read the CSV) {b:.2f} s; target <= {TARGET_S:.0f} s: "
          f"{'met' if r <= TARGET_S else 'NOT met'}")
    print(f"  {said}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
