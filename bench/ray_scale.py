"""Ray executor vs the local process pool on the same machine (SPEC §8: >= 0.75 x the local
throughput, identical results), for a simulated study of scripted participants.

    .venv/bin/python bench/ray_scale.py [--participants 12] [--jobs 2] [--models models/pilot]
    .venv/bin/python bench/ray_scale.py --write-protocol protocols/simulated_1000.toml --participants 1000

Writes a protocol of N scripted participants with varied error, coarse-answer and response-time
parameters (the same generator as protocols/simulated_1000.toml), runs it afresh with
`leapt-study run --executor local --jobs J` and then `--executor ray --jobs J` (a local Ray cluster
of J CPUs on 127.0.0.1, started by the run and counted in its time), each as its own process,
and prints participants per minute of each, their ratio, and whether results.csv is
byte-identical. Needs the `cluster` extra (`pip install -e '.[cluster]'`).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TARGET = 0.75


def protocol_text(n: int, study: str, episodes: int = 1, particles: int = 32, seed: int = 2026) -> str:
    """A protocol of `n` scripted participants (ids Q0001..) whose error rates are uniform in
    [0, 0.2], coarse-answer rates in [0, 0.3] and median response times in [0.8, 2.5] s, drawn
    from `seed` (so the file is reproducible)."""
    rng = np.random.default_rng([seed, n])
    lines = [f"# A simulated study: {n} scripted participants with varied parameters, written by",
             f"# `python bench/ray_scale.py --write-protocol PATH --participants {n}`. Run it on a cluster with",
             "# `leapt-study run PATH --executor ray --address ADDR` (docs/SCALE.md).",
             "[study]", f'id = "{study}"', f"seed = {seed}", 'tasks = ["fetch_tool", "table_assembly"]',
             'methods = ["leapt_transformer", "leapt_gru", "baseline_s", "baseline_d"]',
             f"episodes_per_task = {episodes}", f"particles = {particles}", 'counterbalance = "latin_square"',
             'model_preset = "pilot"', "", "[robot.fetch_tool]", 'order = ["colour", "type"]', "",
             "[robot.table_assembly]", ""]
    width = max(4, len(str(n)))
    for i in range(1, n + 1):
        err, coarse, rt = rng.uniform(0, 0.2), rng.uniform(0, 0.3), rng.uniform(0.8, 2.5)
        lines += ["[[participants]]", f'id = "Q{i:0{width}d}"', 'kind = "scripted"', f"seed = {10_000 + i}",
                  f"params = {{ error_rate = {err:.4f}, coarse_rate = {coarse:.4f}, rt_median = {rt:.3f} }}", ""]
    return "\n".join(lines)


def run(protocol: Path, out: Path, executor: str, jobs: int, models: str) -> tuple[float, dict]:
    """One fresh session in its own process; (wall seconds including start-up, timing.json)."""
    cmd = [sys.executable, "-m", "study.cli", "run", str(protocol), "--out", str(out), "--models", models,
           "--jobs", str(jobs), "--no-report", "--executor", executor]
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    return wall, json.loads((out / "timing.json").read_text())


def main() -> None:
    """Write a protocol, or run the comparison and print it."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--participants", type=int, default=12, help="scripted participants (default 12)")
    ap.add_argument("--episodes", type=int, default=1, help="episodes per task (default 1)")
    ap.add_argument("--jobs", type=int, default=2, help="local pool workers = Ray CPUs (default 2)")
    ap.add_argument("--models", default="models/pilot", help="models folder (default models/pilot)")
    ap.add_argument("--write-protocol", metavar="PATH", default=None,
                    help="only write the generated protocol to PATH and validate it")
    args = ap.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    if args.write_protocol:
        from study.protocol import load_protocol

        path = Path(args.write_protocol)
        path.write_text(protocol_text(args.participants, path.stem, episodes=args.episodes), encoding="utf-8")
        print(f"{path}: {len(load_protocol(path).participants)} participants, valid")
        return
    with tempfile.TemporaryDirectory() as tmp:
        protocol = Path(tmp) / "simulated.toml"
        protocol.write_text(protocol_text(args.participants, "simulated", episodes=args.episodes), encoding="utf-8")
        rows = {}
        for executor in ("local", "ray"):
            out = Path(tmp) / executor
            rows[executor] = (*run(protocol, out, executor, args.jobs, args.models), out)
        same = (rows["local"][2] / "results.csv").read_bytes() == (rows["ray"][2] / "results.csv").read_bytes()
    n = args.participants
    print(f"\nsimulated study: {n} scripted participants x 2 tasks x {args.episodes} episode(s), jobs={args.jobs}")
    print(f"{'executor':<8} {'wall s':>8} {'session s':>10} {'participants/min':>17}")
    for executor, (wall, timing, _) in rows.items():
        print(f"{executor:<8} {wall:>8.1f} {timing['wall_s']:>10.1f} {60 * n / wall:>17.1f}")
    ratio = rows["local"][0] / rows["ray"][0]
    print(f"ray / local throughput: {ratio:.2f} x   (target >= {TARGET}; wall time incl. process and cluster start-up)")
    print(f"results.csv byte-identical: {'yes' if same else 'NO'}")
    if not same:
        sys.exit(1)


if __name__ == "__main__":
    main()
