"""`leapt-study stats` on large studies: wall time and peak memory for n = 100 ... 10,000 subjects
x 5 conditions (SPEC §8: 10,000 x 5 in <= 10 s and <= 1 GB).

Each size runs `leapt-study stats FILE --json` in its own process under a memory guard
(RLIMIT_AS, --limit-gb, default 4), so a regression fails with a MemoryError instead of filling
the machine. Peak memory is that process's maximum resident set size (interpreter and imports
included). The baseline, measured in the same run, is a fresh process that only reads the same
CSV with pandas (what any analysis of the file must pay).

    .venv/bin/python bench/stats_scale.py [--sizes 100,1000,2000,5000,10000] [--limit-gb 4]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
TARGET_S, TARGET_GB, TARGET_N = 10.0, 1.0, 10_000


def write_csv(path: Path, n: int, k: int = 5, seed: int = 3) -> None:
    """The issue's table: subject S<i>, condition c<j>, y ~ N(0, 1) (plus a small effect)."""
    rng = np.random.default_rng(seed)
    y = rng.normal(size=(n, k)) + 0.1 * np.arange(k)
    pd.DataFrame({"subject": np.repeat([f"S{i}" for i in range(n)], k),
                  "cond": np.tile([f"c{j}" for j in range(k)], n),
                  "y": y.ravel()}).to_csv(path, index=False)


# The child: guard memory, run the command with stdout discarded, print its own peak RSS (KiB).
CHILD = """
import contextlib, io, resource, sys
limit = int(sys.argv[1])
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
if sys.argv[2] == "stats":
    from study.cli import main
    with contextlib.redirect_stdout(io.StringIO()):
        rc = main(sys.argv[2:])
else:
    import pandas as pd
    pd.read_csv(sys.argv[3], dtype=str)
    rc = 0
print("PEAK_KIB", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr)
sys.exit(rc)
"""


def run_guarded(args: list[str], limit_bytes: int) -> tuple[float, float, int, str]:
    """Run the child on `args` under the memory guard: (seconds, peak RSS GB, exit code, last
    stderr line)."""
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", CHILD, str(limit_bytes), *args], cwd=ROOT,
                          capture_output=True, text=True, check=False)
    seconds = time.perf_counter() - t0
    lines = proc.stderr.strip().splitlines()
    peak = next((float(ln.split()[1]) / 1024**2 for ln in lines if ln.startswith("PEAK_KIB")),
                float("nan"))
    other = [ln for ln in lines if not ln.startswith("PEAK_KIB")]
    return seconds, peak, proc.returncode, other[-1] if other else ""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="100,1000,2000,5000,10000", help="comma-separated n")
    ap.add_argument("--limit-gb", type=float, default=4.0, help="address-space guard per run")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    limit = int(args.limit_gb * 1024**3)
    print(f"leapt-study stats FILE --dv y --within cond --subject subject --json  "
          f"(k = 5, guard {args.limit_gb:g} GB address space)")
    print(f"{'n':>7} {'rows':>7} {'stats s':>8} {'peak GB':>8} {'baseline s':>10} {'base GB':>8}  result")
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            csv = Path(tmp) / f"n{n}.csv"
            write_csv(csv, n)
            base_s, base_gb, _, _ = run_guarded(["read", str(csv)], limit)
            s, gb, rc, err = run_guarded(["stats", str(csv), "--dv", "y", "--within", "cond",
                                          "--subject", "subject", "--json"], limit)
            verdict = "ok" if rc == 0 else f"exit {rc}: {err}"
            if n == TARGET_N:
                met = rc == 0 and s <= TARGET_S and gb <= TARGET_GB
                ok &= met
                verdict += f"  (target <= {TARGET_S:g} s, <= {TARGET_GB:g} GB: {'met' if met else 'NOT met'})"
            print(f"{n:>7} {5 * n:>7} {s:>8.2f} {gb:>8.3f} {base_s:>10.2f} {base_gb:>8.3f}  {verdict}",
                  flush=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
