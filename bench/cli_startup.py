"""Seconds until `leapt-study` answers: `--help` of the CLI and of every command, `--version`,
`completion bash`, and the refusal of a bad protocol (a missing path, bad TOML, a schema error, a
task option the task refuses), each beside `python -c pass` measured in the same run.

    .venv/bin/python bench/cli_startup.py [--repeats 3] [--root DIR]

Each measurement is a fresh interpreter (cold-ish: its imports are what it costs, the page cache
is whatever it is), the median of the repeats. Targets: every `--help` <= 1 s, a bad path, bad
TOML or schema error refused in <= 1.5 s. `--root DIR` times another checkout of the project
instead (e.g. `git archive HEAD | tar -x -C /tmp/head`: the code before a change), through
`python -m study.cli` with DIR first on the path.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HELP_TARGET, REFUSAL_TARGET = 1.0, 1.5
BAD = {  # protocol files, and the stage that refuses them
    "bad TOML": "[study\n",
    "schema error ([study] key)": '[study]\nid = "x"\nbogus = 1\n',
    "task option ([robot.fetch_tool])": (ROOT / "protocols" / "smoke.toml").read_text(encoding="utf-8")
    .replace("[[participants]]", '[robot.fetch_tool]\norder = ["size"]\n\n[[participants]]', 1),
}


def seconds(cmd: list[str], repeats: int, env: dict[str, str], cwd: Path, expect: int | None = 0) -> float:
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, env=env, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        runs.append(time.perf_counter() - t0)
        if expect is not None and proc.returncode != expect:
            raise SystemExit(f"{' '.join(cmd)}: exit {proc.returncode}, expected {expect}\n{proc.stderr}")
    return statistics.median(runs)


def cases(cli: list[str], tmp: Path, commands: list[str]) -> list[tuple[str, list[str], int, float]]:
    """(label, command line, expected exit code, target seconds or 0 for none)."""
    out = [("leapt-study --help", [*cli, "--help"], 0, HELP_TARGET),
           ("leapt-study --version", [*cli, "--version"], 0, HELP_TARGET)]
    out += [(f"leapt-study {c} --help", [*cli, c, "--help"], 0, HELP_TARGET) for c in commands]
    out.append(("run: missing protocol path", [*cli, "run", str(tmp / "missing.toml")], 2, REFUSAL_TARGET))
    for label, text in BAD.items():
        path = tmp / f"{len(out)}.toml"
        path.write_text(text, encoding="utf-8")
        out.append((f"run: {label}", [*cli, "run", str(path), "--out", str(tmp / "out")], 2,
                    REFUSAL_TARGET))
    if "completion" in commands:
        out.append(("leapt-study completion bash", [*cli, "completion", "bash"], 0, 0.0))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--root", type=Path, default=ROOT, help="the checkout to time (default: this one)")
    args = ap.parse_args()
    root = args.root.resolve()
    env = {**os.environ, "PYTHONPATH": str(root)}
    cli = [sys.executable, "-m", "study.cli"]
    script = Path(sys.executable).parent / "leapt-study"
    if root == ROOT and script.exists():
        cli = [str(script)]  # the installed entry point, as a user runs it
    commands = sorted(p.stem for p in (root / "study" / "commands").glob("*.py") if p.stem != "__init__")
    with tempfile.TemporaryDirectory() as tmp:
        bare = seconds([sys.executable, "-c", "pass"], args.repeats, env, root)
        print(f"{root}: median of {args.repeats} fresh processes each")
        print(f"{'python -c pass':<42}{bare:7.2f} s")
        failed = []
        for label, cmd, code, target in cases(cli, Path(tmp), commands):
            if label == "leapt-study --version" and "--version" not in subprocess.run(
                    [*cli, "--help"], env=env, cwd=root, capture_output=True, text=True).stdout:
                continue  # a checkout from before --version
            t = seconds(cmd, args.repeats, env, root, expect=None if root != ROOT else code)
            verdict = "" if not target else ("  ok" if t <= target else "  OVER") + f" (target <= {target:g} s)"
            if target and t > target:
                failed.append(label)
            print(f"{label:<42}{t:7.2f} s  ({t - bare:+.2f} s beyond python -c pass){verdict}")
    print(f"over the target: {', '.join(failed)}" if failed else "every target met")


if __name__ == "__main__":
    main()
