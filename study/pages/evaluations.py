"""The evaluations a results page is written from: `results/evaluate/` (the shipped models, seed
0) and `results/evaluate_seeds/<task>_s<k>/` (other training seeds), each a `results.csv` with its
`meta.json`. Only evaluations on balanced test plans are read; others are named and left out.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from study.errors import UserError

#: test plans that hold every hidden state equally often (meta.json "plan")
BALANCED_PLANS = ("balanced-blocks", "cyclic-blocks")


@dataclass
class Evaluation:
    """One evaluation run of one task: its label ("seed 0"), folder, meta and rows."""

    label: str
    folder: Path
    meta: dict
    rows: pd.DataFrame

    @property
    def plan(self) -> str:
        return str(self.meta.get("plan", "unbalanced"))


def _read(folder: Path, root: Path) -> tuple[dict, pd.DataFrame]:
    meta_path, csv_path = folder / "meta.json", folder / "results.csv"
    for p in (meta_path, csv_path):
        if not p.is_file():
            raise UserError(f"{p.relative_to(root)} is missing; rerun `leapt-study evaluate --out "
                            f"{folder.relative_to(root)}` or remove the folder")
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
        rows = pd.read_csv(csv_path)
    except (json.JSONDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError) as err:
        raise UserError(f"{folder.relative_to(root)}: unreadable results ({' '.join(str(err).split())}); "
                        "rerun the evaluation that wrote it") from None
    return meta, rows


def _seed_label(folder: Path) -> str:
    tail = folder.name.rsplit("_s", 1)[-1]
    return f"seed {tail}" if tail.isdigit() else folder.name


def load_evaluations(root: Path) -> tuple[dict[str, list[Evaluation]], list[str]]:
    """Per task, its evaluations on balanced plans (seed 0 first); and the folders left out
    because their plan is not balanced."""
    root = Path(root)
    found: dict[str, list[Evaluation]] = {}
    left_out: list[str] = []
    folders = [(root / "results" / "evaluate", "seed 0")]
    seeds = root / "results" / "evaluate_seeds"
    if seeds.is_dir():
        folders += [(d, _seed_label(d)) for d in sorted(seeds.iterdir()) if d.is_dir()]
    for folder, label in folders:
        meta, rows = _read(folder, root)
        for task, per_task in rows.groupby("task", sort=False):
            ev = Evaluation(label, folder, meta, per_task.reset_index(drop=True))
            if ev.plan not in BALANCED_PLANS:
                left_out.append(f"{folder.relative_to(root)} ({task})")
                continue
            found.setdefault(str(task), []).append(ev)
    return found, left_out
