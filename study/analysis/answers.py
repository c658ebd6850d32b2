"""The DV by what the participant answered: steps after an honest answer, after any other answer
(a wrong or coarse one: the participant's noise), and steps where the robot asked nothing; and
the exchanges themselves (how often the answer was the honest one, how long it took).

A session folder's `trials.csv` (one row per exchange, study.results.TRIAL_FIELDS) says which
steps followed which answer; a folder without it (an earlier session) falls back on the dialogue
columns of `results.csv` (study.results.DIALOGUE_FIELDS); results without either have no such
breakdown. Practice exchanges are left out.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from study.analysis.report_render import Block
from study.names import display

#: the kinds of step, in report order, with their labels
KINDS = (("honest", "answered as a Bayes-rational participant would"),
         ("other", "answered otherwise (a wrong or coarse answer)"),
         ("none", "nothing asked"))
STEP_KEY = ["participant", "task", "episode", "step"]


def answer_kind(df: pd.DataFrame) -> pd.Series:
    """Per row: "none" (no query), "honest" (answer == honest_answer) or "other"."""
    query = df["query"].fillna("").astype(str)
    answer, honest = df["answer"].fillna("").astype(str), df["honest_answer"].fillna("").astype(str)
    kind = pd.Series("other", index=df.index)
    kind[answer == honest] = "honest"
    kind[query == ""] = "none"
    return kind


def trial_kind(df: pd.DataFrame, trials: pd.DataFrame) -> pd.Series:
    """Per results row: "honest" or "other" by the exchange of trials.csv that led to its step,
    "none" where there was no exchange."""
    t = trials.loc[~trials["practice"], STEP_KEY + ["agree"]].drop_duplicates(STEP_KEY)
    keys = df[STEP_KEY].astype({"participant": str, "task": str, "episode": int, "step": int})
    agree = keys.merge(t, on=STEP_KEY, how="left")["agree"].to_numpy()
    kind = np.where(pd.isna(agree), "none", np.where(agree == True, "honest", "other"))  # noqa: E712
    return pd.Series(kind, index=df.index)


def has_dialogue(df: pd.DataFrame) -> bool:
    """Whether `df` carries the per-step dialogue columns."""
    return {"query", "answer", "honest_answer"} <= set(df.columns)


def by_answer(df: pd.DataFrame, task: str, dv: str, methods: list[str],
              trials: pd.DataFrame | None = None) -> list[list[str]]:
    """Table rows: kind of step, its number of steps, then the mean `dv` of each method."""
    rows = df[(df["task"] == task) & (df["measure"] == dv) & df["method"].isin(methods)]
    rows = rows.assign(kind=answer_kind(rows) if trials is None else trial_kind(rows, trials))
    steps = rows.drop_duplicates(["participant", "episode", "step"])
    means = rows.groupby(["kind", "method"])["value"].mean()
    out = []
    for kind, label in KINDS:
        n = int((steps["kind"] == kind).sum())
        if n:
            out.append([label, str(n), *(f"{means.get((kind, m), float('nan')):.3f}" for m in methods)])
    return out


def exchange_rows(trials: pd.DataFrame, task: str) -> list[list[str]]:
    """Per query of the task (in order of first use), then all: exchanges, the share answered
    honestly and the median response time."""
    t = trials[(trials["task"] == task) & ~trials["practice"]]
    out = []
    for label, g in [*t.groupby("query", sort=False), ("all", t)]:
        if len(g):
            out.append([str(label), str(len(g)), f"{100 * float(g['agree'].mean()):.0f}",
                        f"{float(g['response_time'].median()):.2f}"])
    return out if len(t) else []


def answer_blocks(df: pd.DataFrame, trials: pd.DataFrame | None, task: str, methods: list[str],
                  dv: str) -> list[Block]:
    """The exchanges (from trials.csv) and the DV by the participant's answer; none for results
    without the dialogue."""
    if trials is None and not has_dialogue(df):
        return []
    blocks = [Block("heading", "By the participant's answer", level=3)]
    rows = exchange_rows(trials, task) if trials is not None else []
    if rows:
        blocks.append(Block("table", headers=["Query", "Exchanges", "Honest answers (%)", "Median RT (s)"],
                            rows=rows, caption=f"{display(task)}: the exchanges, by the robot's query",
                            note="From trials.csv (practice exchanges left out): honest = the answer a "
                                 "Bayes-rational participant in that seat would give; RT = response time."))
    blocks += [Block("para", f"Mean {display(dv)} per step, by what the participant had just answered "
                     "(descriptive; steps are not independent)."),
               Block("table", headers=["Step", "Steps", *(display(m) for m in methods)],
                     rows=by_answer(df, task, dv, methods, trials),
                     caption=f"{display(task)}: mean {display(dv)} per step by the participant's answer",
                     note="Steps = the steps of that kind over participants and episodes; the means are "
                          "over those steps (descriptive).")]
    return blocks
