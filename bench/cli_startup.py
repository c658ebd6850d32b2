"""Seconds from `leapt-study run …` to the end of argument parsing: the command's own parser
against the parser of every command (what the CLI built before), measured in the same run.

    .venv/bin/python bench/cli_startup.py [--repeats 5]

Each measurement is a fresh interpreter (imports are what it costs), median of the repeats.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

LAZY = "from study.cli import build_parser\nbuild_parser('run').parse_args(['run', 'protocols/smoke.toml'])"
FULL = "from study.cli import build_parser\nbuild_parser().parse_args(['run', 'protocols/smoke.toml'])"
BARE = "pass"


def seconds(code: str, repeats: int) -> float:
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True)
        runs.append(time.perf_counter() - t0)
    return statistics.median(runs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    bare = seconds(BARE, args.repeats)
    full = seconds(FULL, args.repeats)
    lazy = seconds(LAZY, args.repeats)
    print(f"bare interpreter             {bare:6.2f} s")
    print(f"every command's parser       {full:6.2f} s")
    print(f"the run command's parser     {lazy:6.2f} s")
    print(f"ratio, run's / every (minus the bare interpreter): {(lazy - bare) / (full - bare):.2f}")


if __name__ == "__main__":
    main()
