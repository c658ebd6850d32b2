"""Scale: the Ray executor vs the local process pool on this machine, and a projection to many.

    .venv/bin/python bench/scale.py [--sizes 12 48 96] [--jobs 2] [--record beliefs] [--models models/pilot]
    .venv/bin/python bench/scale.py --write-protocol protocols/simulated_1000.toml --participants 1000

For each size N, writes a protocol of N scripted participants (one ``[[participant_groups]]``
table: error rates uniform in [0, 0.2], coarse-answer rates in [0, 0.3], median response times in
[0.8, 2.5] s), runs it afresh with `leapt-study run --executor local --jobs J` and then with
`--executor ray --jobs J` (a local Ray cluster of J CPUs on 127.0.0.1, started by the run and
counted in its time), each as its own process, and prints participants per minute of each, their
ratio (SPEC §8 / the scale issue: Ray within 25 % of the local pool), whether results.csv is
byte-identical, and the bytes written per participant. From the local per-participant cost it
then projects a 1,000-participant study on 1, 8 and 64 machines like this one, with the
assumptions printed beside it. `--markdown` prints the tables for docs/SCALE.md. Needs the
`cluster` extra (`pip install -e '.[cluster]'`).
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

ROOT = Path(__file__).resolve().parents[1]
TARGET = 0.75
DRIVER_WRITE_MB_S = 200.0  # assumed sustained write rate of the driver's disk (atomic writes + fsync)


def protocol_text(n: int, study: str, episodes: int = 1, particles: int = 32, seed: int = 2026,
                  record: str = "full") -> str:
    """A protocol of `n` generated scripted participants (ids Q0001..), reproducible from `seed`."""
    lines = [f"# A simulated study: {n} scripted participants with varied parameters, written by",
             f"# `python bench/scale.py --write-protocol PATH --participants {n}`. Run it on a cluster with",
             "# `leapt-study run PATH --executor ray --address ADDR` (docs/SCALE.md).",
             "[study]", f'id = "{study}"', f"seed = {seed}", 'tasks = ["fetch_tool", "table_assembly"]',
             'methods = ["leapt_transformer", "leapt_gru", "baseline_s", "baseline_d"]',
             f"episodes_per_task = {episodes}", f"particles = {particles}", 'counterbalance = "latin_square"',
             'model_preset = "pilot"', f'record = "{record}"', "", "[robot.fetch_tool]", 'order = ["colour", "type"]', "",
             "[robot.table_assembly]", "",
             "[[participant_groups]]", f"count = {n}", 'kind = "scripted"', 'id_prefix = "Q"', "seed_base = 10000",
             "[participant_groups.distributions]",
             "error_rate = { uniform = [0.0, 0.2] }", "coarse_rate = { uniform = [0.0, 0.3] }",
             "rt_median = { uniform = [0.8, 2.5] }", ""]
    return "\n".join(lines)


def run(protocol: Path, out: Path, executor: str, jobs: int, models: str) -> tuple[float, dict]:
    """One fresh session in its own process; (wall seconds including start-up, timing.json)."""
    cmd = [sys.executable, "-m", "study.cli", "run", str(protocol), "--out", str(out), "--models", models,
           "--jobs", str(jobs), "--no-report", "--executor", executor]
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    return wall, json.loads((out / "timing.json").read_text())


def folder_bytes(out: Path) -> int:
    return sum(p.stat().st_size for p in out.rglob("*") if p.is_file())


def projection(cpu_s: float, bytes_per: float, jobs: int, n: int = 1000) -> list[tuple[int, float]]:
    """(machines, hours) for `n` participants: compute spread over `jobs` cores per machine, plus
    the driver writing every participant's files (the only serial part)."""
    rows = []
    for machines in (1, 8, 64):
        compute = n * cpu_s / (jobs * machines)
        io = n * bytes_per / (DRIVER_WRITE_MB_S * 1e6)
        rows.append((machines, (compute + io) / 3600))
    return rows


def main() -> None:
    """Write a protocol, or run the comparison and print it."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[12, 48, 96], help="study sizes (default 12 48 96)")
    ap.add_argument("--participants", type=int, default=1000, help="with --write-protocol: how many (default 1000)")
    ap.add_argument("--episodes", type=int, default=1, help="episodes per task (default 1)")
    ap.add_argument("--jobs", type=int, default=2, help="local pool workers = Ray CPUs (default 2)")
    ap.add_argument("--record", default="beliefs", choices=["full", "beliefs", "none"],
                    help="what the sessions record (default beliefs)")
    ap.add_argument("--models", default="models/pilot", help="models folder (default models/pilot)")
    ap.add_argument("--markdown", action="store_true", help="print the tables as markdown")
    ap.add_argument("--write-protocol", metavar="PATH", default=None,
                    help="only write the generated protocol to PATH and validate it")
    args = ap.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    if args.write_protocol:
        from study.session.protocol.load import load_protocol

        path = Path(args.write_protocol)
        path.write_text(protocol_text(args.participants, path.stem, episodes=args.episodes, record=args.record),
                        encoding="utf-8")
        print(f"{path}: {len(load_protocol(path).participants)} participants, valid")
        return
    table = []
    for n in args.sizes:
        with tempfile.TemporaryDirectory() as tmp:
            protocol = Path(tmp) / "simulated.toml"
            protocol.write_text(protocol_text(n, "simulated", episodes=args.episodes, record=args.record), encoding="utf-8")
            res = {}
            for executor in ("local", "ray"):
                out = Path(tmp) / executor
                wall, timing = run(protocol, out, executor, args.jobs, args.models)
                res[executor] = (wall, timing, folder_bytes(out))
            same = (Path(tmp) / "local" / "results.csv").read_bytes() == (Path(tmp) / "ray" / "results.csv").read_bytes()
        table.append((n, res, same))
        print(f"N={n}: local {res['local'][0]:.1f} s, ray {res['ray'][0]:.1f} s, "
              f"ratio {res['local'][0] / res['ray'][0]:.2f}, identical {same}", flush=True)
    sep = " | " if args.markdown else "  "
    head = ["participants", "local s", "local /min", "ray s", "ray /min", "ray / local", "identical", "bytes/participant"]
    print(("| " if args.markdown else "") + sep.join(head) + (" |" if args.markdown else ""))
    if args.markdown:
        print("|" + " --- |" * len(head))
    for n, res, same in table:
        lw, rw = res["local"][0], res["ray"][0]
        cells = [str(n), f"{lw:.1f}", f"{60 * n / lw:.1f}", f"{rw:.1f}", f"{60 * n / rw:.1f}", f"{lw / rw:.2f}",
                 "yes" if same else "NO", f"{res['local'][2] / n / 1e6:.2f} MB"]
        print(("| " if args.markdown else "") + sep.join(cells) + (" |" if args.markdown else ""))
    n, res, _ = table[-1]
    cpu_s = res["local"][0] * args.jobs / n  # core-seconds per participant, start-up amortised
    bytes_per = res["local"][2] / n
    print(f"\nprojection, 1,000 participants (record = {args.record!r}): {cpu_s:.1f} core-s and "
          f"{bytes_per / 1e6:.2f} MB per participant (measured at N={n}), {args.jobs} cores per machine, "
          f"driver writes at {DRIVER_WRITE_MB_S:.0f} MB/s, object-store traffic = the same bytes once")
    for machines, hours in projection(cpu_s, bytes_per, args.jobs):
        print(f"  {machines:>2} machine(s): {hours:6.2f} h")
    ratio = res["local"][0] / res["ray"][0]
    print(f"ray / local throughput at N={n}: {ratio:.2f} x (target >= {TARGET})")
    if not all(same for _, _, same in table):
        sys.exit(1)


if __name__ == "__main__":
    main()
