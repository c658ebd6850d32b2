"""Golden values from R for the mixed model and the RM-ANOVA (tests/test_mixed.py reads them
without R).

    .venv/bin/python tools/r_goldens.py            # rewrite tests/fixtures/r_goldens.json
    .venv/bin/python tools/r_goldens.py --check    # recompute and compare byte for byte
    .venv/bin/python tools/r_goldens.py --session /tmp/mixed_session   # rebuild the session fixtures first

Needs R with lme4 and afex (Debian: `apt-get install -y r-base-core r-cran-lme4 r-cran-afex`).
`tools/r_goldens.R` fits, per dataset of DATASETS, lme4::lmer (REML, as statsmodels MixedLM's
default) and afex::aov_ez; this script passes it the datasets, adds their provenance and the
sha256 of each fixture, and writes the JSON with sorted keys, so the same R gives the same bytes.

The datasets: `obk_long`, O'Brien & Kaiser's (1985) repeated measures shipped with afex
(written to tests/fixtures/rm_obk_long.csv by the R script: id, phase, hour, value; phase is the
within factor, hour the "episode" in which every phase was measured); `bushtucker`, Field's
(2009) data of docs/STATS.md (one observation per subject x condition); and two sessions of ours
(tests/fixtures/mixed_session.toml: 6 participants x 4 methods x 3 episodes of Fetch-Tool, the
human-belief KL per episode): `session_balanced` and `session_unbalanced` (the same with the
episodes of UNBALANCED_DROP removed).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "tests" / "fixtures"
GOLDENS = FIXTURES / "r_goldens.json"
METHODS = ["leapt_transformer", "leapt_gru", "baseline_s", "baseline_d"]
SESSION = {"subject": "participant", "within": "method", "episode": "episode", "dv": "value",
           "levels": METHODS}
DATASETS = [
    {"name": "obk_long", "file": "tests/fixtures/rm_obk_long.csv", "r_data": "afex::obk.long",
     "subject": "id", "within": "phase", "episode": "hour", "dv": "value", "levels": ["pre", "post", "fup"],
     "source": "O'Brien & Kaiser (1985), as afex::obk.long (between factors dropped)"},
    {"name": "bushtucker", "file": "tests/fixtures/rm_bushtucker.csv", "subject": "celebrity",
     "within": "animal", "dv": "retch",
     "levels": ["stick_insect", "kangaroo_testicle", "fish_eye", "witchetty_grub"],
     "source": "Field (2009), Discovering Statistics Using SPSS, ch. 13 (docs/STATS.md)"},
    {"name": "session_balanced", "file": "tests/fixtures/mixed_balanced.csv", **SESSION,
     "source": "tests/fixtures/mixed_session.toml, human-belief KL per episode"},
    {"name": "session_unbalanced", "file": "tests/fixtures/mixed_unbalanced.csv", **SESSION,
     "source": "session_balanced without the episodes UNBALANCED_DROP of tools/r_goldens.py"},
]
#: (participant, method, episode) removed from the balanced session: a whole episode of F02 and
#: five single episodes, so that the methods have 14 to 17 episodes each
UNBALANCED_DROP = ({("F02", m, 2) for m in METHODS}
                   | {("F04", "baseline_s", 1), ("F05", "leapt_gru", 0), ("F05", "leapt_gru", 1),
                      ("F03", "baseline_d", 0), ("F06", "leapt_gru", 2)})


def session_fixtures(folder: Path) -> None:
    """The two session fixtures from a finished run of tests/fixtures/mixed_session.toml."""
    df = pd.read_csv(folder / "results.csv", dtype={"participant": str, "method": str})
    d = (df[df["measure"] == "human_belief_kl"]
         .groupby(["participant", "method", "episode"], sort=False)["value"].mean().reset_index())
    d["value"] = d["value"].map(lambda v: round(float(v), 10))
    d.to_csv(FIXTURES / "mixed_balanced.csv", index=False)
    keep = [(p, m, e) not in UNBALANCED_DROP for p, m, e in zip(d["participant"], d["method"], d["episode"],
                                                              strict=True)]
    d[keep].to_csv(FIXTURES / "mixed_unbalanced.csv", index=False)


def compute() -> str:
    """Run R on every dataset; the goldens as JSON text."""
    with tempfile.TemporaryDirectory() as tmp:
        spec, out = Path(tmp) / "spec.json", Path(tmp) / "out.json"
        spec.write_text(json.dumps({"datasets": DATASETS}), encoding="utf-8")
        subprocess.run(["Rscript", str(ROOT / "tools" / "r_goldens.R"), str(spec), str(out)], cwd=ROOT,
                       check=True)
        values = json.loads(out.read_text(encoding="utf-8"))
    for ds in DATASETS:
        values[ds["name"]]["dataset"] = {**{k: v for k, v in ds.items() if k != "name"},
                                         "sha256": hashlib.sha256((ROOT / ds["file"]).read_bytes()).hexdigest()}
    return json.dumps(values, indent=1, sort_keys=True, ensure_ascii=False) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--check", action="store_true", help="recompute and compare with the committed goldens")
    ap.add_argument("--session", type=Path, help="rebuild the session fixtures from this finished run first")
    args = ap.parse_args()
    if args.session:
        session_fixtures(args.session)
    text = compute()
    if args.check:
        same = GOLDENS.read_bytes() == text.encode("utf-8")
        print(f"{GOLDENS.relative_to(ROOT)}: " + ("reproduced byte for byte" if same else "DIFFERS from the recomputed values"))
        return 0 if same else 1
    GOLDENS.write_text(text, encoding="utf-8")
    print(f"wrote {GOLDENS.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
