"""`leapt-study power`: the wall time of 500 simulations x 6 sizes (4 8 12 16 24 32 participants;
target <= 2 min for the whole command) beside baselines measured in the same run:

- one mixed-model fit (statsmodels MixedLM, REML) of the same study, what refitting the model to
  every simulated study would cost 3,000 times over;
- the same simulation unvectorised: --slow simulated studies of 8 participants, each analysed by
  `study.analysis.stats.analyze` as the report analyses a study, scaled to the 3,000 studies.

The study is a seeded demo folder (tests/demo_results.py: 12 participants x 2 tasks x 4 methods
x 4 episodes), or --study DIR.

    .venv/bin/python bench/power.py [--study DIR] [--simulations 500] [--slow 40]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from demo_results import write_demo_results  # noqa: E402
from stats_tables import tidy  # noqa: E402

from study.analysis.power import PowerModel, power_curve, simulate_means  # noqa: E402
from study.analysis.power_study import fit_models  # noqa: E402
from study.analysis.stats import analyze  # noqa: E402

SIZES = [4, 8, 12, 16, 24, 32]
TARGET_S = 120.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--study", type=Path)
    ap.add_argument("--simulations", type=int, default=500)
    ap.add_argument("--slow", type=int, default=40, help="studies analysed one at a time (baseline)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        study = args.study or write_demo_results(Path(tmp) / "demo", seed=2, n_participants=12, episodes=4, steps=5)
        t0 = time.perf_counter()
        fits = fit_models(study, "bonf")
        fit_s = (time.perf_counter() - t0) / len(fits)
        models = [PowerModel.from_fit(f) for _, f in fits]
        t0 = time.perf_counter()
        for i, m in enumerate(models):
            power_curve(m, SIZES, args.simulations, seed=0, stream=i)
        sim_s = time.perf_counter() - t0
        y = simulate_means(models[0], 8, args.slow, np.random.default_rng(0))
        t0 = time.perf_counter()
        for s in range(args.slow):
            analyze(tidy(y[s]), "y", "cond", "subject")
        per_study = (time.perf_counter() - t0) / args.slow
        out = Path(tmp) / "power.csv"
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "study.cli", "power", str(study), "--simulations",
                               str(args.simulations), "--out", str(out)], cwd=ROOT, capture_output=True, text=True)
        cmd_s = time.perf_counter() - t0
        assert proc.returncode == 0, proc.stderr
    studies = args.simulations * len(SIZES) * len(models)
    print(f"{args.simulations} simulations x {len(SIZES)} sizes x {len(models)} task(s) = {studies:,} studies")
    print(f"  vectorised simulation and tests: {sim_s:.2f} s")
    print(f"  whole `leapt-study power` command (start-up, load, fit, simulate, figure): {cmd_s:.1f} s; "
          f"target <= {TARGET_S:.0f} s: {'met' if cmd_s <= TARGET_S else 'NOT met'}")
    print(f"  baseline, one MixedLM fit: {fit_s:.2f} s (x {studies:,} refits: {fit_s * studies / 60:.0f} min)")
    print(f"  baseline, unvectorised (analyze() per study, n = 8): {per_study * 1e3:.1f} ms per study "
          f"(x {studies:,}: {per_study * studies:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
