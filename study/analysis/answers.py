"""The DV by what the participant answered: steps after an honest answer, after any other answer
(a wrong or coarse one: the participant's noise), and steps where the robot asked nothing.

A session's `results.csv` carries each step's dialogue (`study.results.DIALOGUE_FIELDS`); a
results table without those columns (an earlier session) has no such breakdown.
"""

from __future__ import annotations

import pandas as pd

#: the kinds of step, in report order, with their labels
KINDS = (("honest", "answered as a Bayes-rational participant would"),
         ("other", "answered otherwise (a wrong or coarse answer)"),
         ("none", "nothing asked"))


def answer_kind(df: pd.DataFrame) -> pd.Series:
    """Per row: "none" (no query), "honest" (answer == honest_answer) or "other"."""
    query = df["query"].fillna("").astype(str)
    answer, honest = df["answer"].fillna("").astype(str), df["honest_answer"].fillna("").astype(str)
    kind = pd.Series("other", index=df.index)
    kind[answer == honest] = "honest"
    kind[query == ""] = "none"
    return kind


def has_dialogue(df: pd.DataFrame) -> bool:
    """Whether `df` carries the per-step dialogue columns."""
    return {"query", "answer", "honest_answer"} <= set(df.columns)


def by_answer(df: pd.DataFrame, task: str, dv: str, methods: list[str]) -> list[list[str]]:
    """Table rows: kind of step, its number of steps, then the mean `dv` of each method."""
    rows = df[(df["task"] == task) & (df["measure"] == dv) & df["method"].isin(methods)]
    rows = rows.assign(kind=answer_kind(rows))
    steps = rows.drop_duplicates(["participant", "episode", "step"])
    means = rows.groupby(["kind", "method"])["value"].mean()
    out = []
    for kind, label in KINDS:
        n = int((steps["kind"] == kind).sum())
        if n:
            out.append([label, str(n), *(f"{means.get((kind, m), float('nan')):.3f}" for m in methods)])
    return out
