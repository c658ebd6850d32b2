"""The report's "Query policies" section (sessions with a query design): per task, the robot's
per-episode measures by policy condition and human pose, a one-way repeated-measures ANOVA over
the policy conditions per measure (and per method for the final robot-belief KL), and the
query-policy targets.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy import stats as sps

from study.analysis import apa
from study.analysis.report_load import ROBOT_METHOD
from study.analysis.report_render import Block
from study.analysis.rm_results import RMAnalysis
from study.analysis.stats import analyze
from study.errors import UserError
from study.manifest import SessionManifest
from study.names import display

POLICY_MEASURES = (("useless_queries", "useless queries (answered nothing / cannot see)"),
                   ("queries_asked", "queries asked"),
                   ("correct_action", "correct final action (share)"),
                   ("steps_to_act", "steps until the robot acts on one hypothesis (T if never)"))
#: the measures by name, as the prose and the tables show them
MEASURE_NAMES = {**{m: text.split(" (")[0] for m, text in POLICY_MEASURES},
                 "final_robot_belief_kl": "final robot-belief KL"}
POLICY_DISPLAY = {"scripted": "scripted", "information_gain": "information gain"}  #: the policies by name
TARGET_TOLERANCE = 0.10  # the model-driven policy's target: within 10 % of the Bayes-driven one


def condition_label(condition: dict) -> str:
    """A policy condition as the report names it, from its options: "scripted" or "information
    gain (<belief>)" with the belief's display name ("Bayes" or the method's)."""
    opts = next(iter(condition.get("options", {}).values()), {})
    policy = opts.get("policy", "scripted")
    text = POLICY_DISPLAY.get(policy, policy)
    if policy != "information_gain":
        return text
    belief = opts.get("belief", "bayes")
    return f"{text} ({'Bayes' if belief == 'bayes' else display(belief)})"


def condition_roles(session: SessionManifest) -> dict[str, str]:
    """Which condition is the scripted, the model-driven and the Bayes-driven policy."""
    roles: dict[str, str] = {}
    for c in session.design.get("conditions", []):
        opts = next(iter(c.get("options", {}).values()), {})
        if opts.get("policy", "scripted") == "scripted":
            roles.setdefault("scripted", c["id"])
        elif opts.get("belief", "bayes") == "bayes":
            roles.setdefault("bayes", c["id"])
        else:
            roles.setdefault("model", c["id"])
    return roles


def policy_analysis(df: pd.DataFrame, task: str, measure: str, conditions: list[str], source: str,
                    padjust: str = "bonf", method: str = ROBOT_METHOD) -> RMAnalysis:
    """One-way repeated-measures analysis of a per-episode measure over the policy conditions
    (participant means over episodes and poses)."""
    sub = df[(df["task"] == task) & (df["measure"] == measure) & (df["method"] == method)]
    cells = sub.groupby(["participant", "condition"], sort=False)["value"].mean().reset_index()
    return analyze(cells, "value", "condition", "participant", order=conditions, padjust=padjust, source=source)


def policy_means(df: pd.DataFrame, task: str, measure: str, conditions: list[str]) -> pd.DataFrame:
    """Participant × condition means of one robot measure (complete participants only)."""
    sub = df[(df["task"] == task) & (df["measure"] == measure) & (df["method"] == ROBOT_METHOD)]
    wide = sub.groupby(["participant", "condition"])["value"].mean().unstack()
    return wide[[c for c in conditions if c in wide.columns]].dropna()


def _paired(res: RMAnalysis | None, wide: pd.DataFrame, a: str, b: str) -> tuple[float, float, str]:
    """(mean a − b, p, which p): the adjusted post-hoc of the full analysis, or (when the
    omnibus could not be analysed) an unadjusted paired t-test of the two conditions."""
    if res is not None:
        for c in res.posthoc:
            if (c.a, c.b) in ((a, b), (b, a)):
                sign = 1.0 if (c.a, c.b) == (a, b) else -1.0
                return sign * c.mean_diff, c.p_adj, "adj."
    diff = (wide[a] - wide[b]).to_numpy(float)
    if len(diff) < 2 or np.allclose(diff, diff[0]):
        return float(diff.mean()) if len(diff) else math.nan, 1.0 if np.allclose(diff, 0) else 0.0, "exact"
    return float(diff.mean()), float(sps.ttest_1samp(diff, 0.0).pvalue), "unc."


def policy_target_rows(df: pd.DataFrame, task: str, conditions: list[str], results: dict[str, RMAnalysis],
                 roles: dict[str, str]) -> list[list[str]]:
    """The query-policy targets of one task: fewer useless queries than scripted (significant), not
    worse on correct actions, within 10 % of the Bayes-driven policy on every measure."""
    rows = []
    s, m, b = roles.get("scripted"), roles.get("model"), roles.get("bayes")
    for measure, lower, text in (("useless_queries", True, "asks fewer useless queries than"),
                                 ("correct_action", False, "is not worse on correct actions than")):
        wide = policy_means(df, task, measure, conditions)
        if not (s and m) or s not in wide or m not in wide or wide.empty:
            continue
        diff, p, kind = _paired(results.get(measure), wide, m, s)
        ok = (diff < 0 and p < 0.05) if lower else not (diff < 0 and p < 0.05)
        rows.append([f"{m} {text} {s}", f"M diff {apa.num(diff, 3)}, p ({kind}) {apa.p_cell(p)}",
                     "met" if ok else "missed"])
    if m and b:
        for measure, _ in POLICY_MEASURES:
            wide = policy_means(df, task, measure, conditions)
            if m not in wide or b not in wide or wide.empty:
                continue
            mm, mb = float(wide[m].mean()), float(wide[b].mean())
            gap = mm - mb
            rel = abs(gap) / abs(mb) if abs(mb) > 1e-12 else (0.0 if abs(gap) < 1e-12 else math.inf)
            rows.append([f"{m} within 10 % of {b}: {MEASURE_NAMES[measure]}",
                         f"{apa.num(mm, 3)} vs {apa.num(mb, 3)} (gap {apa.num(gap, 3)}, "
                         f"{'∞' if math.isinf(rel) else f'{100 * rel:.0f} %'})",
                         "met" if rel <= TARGET_TOLERANCE else "missed"])
    return rows


def query_policy_section(df: pd.DataFrame, session: SessionManifest, methods: list[str], source: str,
                         padjust: str = "bonf") -> tuple[list[Block], dict[str, list[list[str]]]]:
    """The "Query policies" section (sessions with a query design): per task, the robot's
    per-episode measures by condition and human pose, a one-way repeated-measures ANOVA over the
    policy conditions for each measure (and for each method's final robot-belief KL), and the
    query-policy targets; and those targets' rows (`policy_target_rows`) by task."""
    if not session.query_design or "condition" not in df.columns:
        return [], {}
    conditions = [c["id"] for c in session.design["conditions"]]
    labels = {c["id"]: condition_label(c) for c in session.design["conditions"]}
    blocks = [Block("heading", "Query policies"),
              Block("para", "Robot query policy as a within-subject factor: "
                    + ", ".join(f"{c} = {labels[c]}" for c in conditions)
                    + ". Per-episode measures, averaged per participant over episodes (and human poses); "
                    "one-way repeated-measures ANOVA over the policy conditions with the same machinery as "
                    f"above ({apa.PADJUST_NAMES.get(padjust, padjust)}-adjusted paired post-hocs). Formula: docs/MODELS.md, \"Query policies\".")]
    if len(conditions) < 2:
        return blocks + [Block("para", "Only one policy condition: nothing to compare.")], {}
    roles = condition_roles(session)
    robot = df[df["method"] == ROBOT_METHOD]
    targets: dict[str, list[list[str]]] = {}
    for task in session.tasks:
        task_blocks, targets[task] = _policy_task_blocks(df, robot[robot["task"] == task], task, methods,
                                                         conditions, labels, roles, source, padjust)
        blocks += task_blocks
    return blocks, targets


def _policy_task_blocks(df: pd.DataFrame, sub: pd.DataFrame, task: str, methods: list[str],
                        conditions: list[str], labels: dict[str, str], roles: dict[str, str],
                        source: str, padjust: str) -> tuple[list[Block], list[list[str]]]:
    """One task's part of the "Query policies" section (`sub`: the task's robot rows) and its
    target rows."""
    title = display(task)
    blocks = [Block("heading", f"{title}: query policies")]
    if sub.empty:
        return blocks + [Block("para", "No per-episode measures for this task.")], []
    blocks.append(_pose_table(sub, conditions))
    measure_blocks, results = _policy_measure_blocks(df, task, conditions, labels, source, padjust)
    blocks += measure_blocks
    blocks += _final_kl_blocks(df, task, methods, conditions, source, padjust)
    targets = policy_target_rows(df, task, conditions, results, roles)
    if targets:
        blocks += [Block("heading", f"{title}: targets", level=3),
                   Block("table", headers=["Target", "Measured", "Verdict"], rows=targets)]
    return blocks, targets


def _pose_table(sub: pd.DataFrame, conditions: list[str]) -> Block:
    """The mean of each per-episode measure per policy condition x human pose (one task)."""
    cell = sub.pivot_table(index=["condition", "human_pose"], columns="measure", values="value", aggfunc="mean")
    shown = [m for m, _ in POLICY_MEASURES if m in cell.columns]
    return Block("table", headers=["Condition", "Human pose", *(MEASURE_NAMES[m] for m in shown)],
                 rows=[[c, str(pose), *(apa.num(float(cell.loc[(c, pose), m]), 2) for m in shown)]
                       for c in conditions for pose in sorted(set(sub["human_pose"].astype(str)))
                       if (c, pose) in cell.index])


def _policy_measure_blocks(df: pd.DataFrame, task: str, conditions: list[str], labels: dict[str, str],
                           source: str, padjust: str) -> tuple[list[Block], dict[str, RMAnalysis]]:
    """Per policy measure of one task: descriptives, the RM-ANOVA over the conditions and its
    post-hocs (or why it was not analysed); and the analyses by measure."""
    title = display(task)
    blocks: list[Block] = []
    results: dict[str, RMAnalysis] = {}
    for measure, text in POLICY_MEASURES:
        blocks.append(Block("heading", f"{title}: {text}", level=3))
        try:
            res = policy_analysis(df, task, measure, conditions, source, padjust)
        except UserError as err:
            blocks.append(Block("para", f"Not analysed: {err}"))
            continue
        results[measure] = res
        blocks += [Block("table", headers=apa.DESCRIPTIVE_HEADERS, rows=apa.descriptive_rows(res, labels)),
                   Block("para", f"{title}, {MEASURE_NAMES[measure]}: {apa.omnibus_line(res)}."),
                   Block("table", headers=apa.POSTHOC_HEADERS, rows=apa.posthoc_rows(res, labels))]
    return blocks, results


def _final_kl_blocks(df: pd.DataFrame, task: str, methods: list[str], conditions: list[str],
                     source: str, padjust: str) -> list[Block]:
    """One task's final robot-belief KL by policy condition: one RM-ANOVA per method."""
    title = display(task)
    lines = []
    for m in methods:
        try:
            res = policy_analysis(df, task, "final_robot_belief_kl", conditions, source, padjust, method=m)
        except UserError as err:
            lines.append([display(m), f"not analysed: {err}", ""])
            continue
        means = ", ".join(f"{d.condition} {apa.num(d.mean, 3)}" for d in res.descriptives)
        lines.append([display(m), means, apa.omnibus_line(res)])
    return [Block("heading", f"{title}: final robot-belief KL by policy, per method", level=3),
            Block("table", headers=["Method", "M per condition", "Policy effect (RM-ANOVA)"], rows=lines)]
