"""The human-study report: `report.md` and a self-contained `report.html` from a recordings folder.

A recordings folder holds `session.json` (the manifest), `results.csv` (tidy:
study, participant, task, method, episode, step, measure, value) and one `.rrd` per
participant. The report only links the `.rrd` files; it never opens them.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from scipy import stats as sps  # noqa: E402

from study import names  # noqa: E402
from study.analysis import answers, apa
from study.analysis.stats import RMAnalysis, analyze  # noqa: E402
from study.errors import UserError  # noqa: E402
from study.outputs import atomic_write, check_output_dir  # noqa: E402

METHODS, display = names.METHODS, names.display
TITLE = "LEAPT human study report"
COLUMNS = ("study", "participant", "task", "method", "episode", "step", "measure", "value")
CURVE_MEASURES = ("human_belief_kl", "robot_belief_kl")
SESSION_FIELDS: dict[str, type | tuple[type, ...]] = {
    "study": str, "protocol_file": str, "protocol_sha256": str, "code_version": str,
    "tasks": list, "methods": list, "episodes_per_task": int, "dv": str,
    "participants": list, "created": str,
}
PARTICIPANT_FIELDS: dict[str, type | tuple[type, ...]] = {
    "id": str, "kind": str, "task_order": list, "seed": int, "recording": (str, type(None)),  # None: record = "none"
}


# --------------------------------------------------------------------------- loading


def _field_error(path: Path, where: str, key: str, want: str) -> UserError:
    """A UserError naming the manifest file and the field."""
    return UserError(f"{path}: field '{where}{key}' must be {want}; fix the manifest "
                     "(it is written by the session runner).")


def _check_fields(obj: Any, spec: dict, path: Path, where: str) -> None:
    """Every key in spec is present with the right type."""
    if not isinstance(obj, dict):
        raise UserError(f"{path}: '{where or 'the top level'}' must be a JSON object.")
    for key, typ in spec.items():
        val = obj.get(key)
        if key not in obj or not isinstance(val, typ) or (typ is int and isinstance(val, bool)):
            raise _field_error(path, where, key, f"a {getattr(typ, '__name__', typ)}"
                               + (" (missing)" if key not in obj else ""))


def load_session(folder: Path) -> dict[str, Any]:
    """Read and validate `session.json`."""
    path = folder / "session.json"
    if not path.is_file():
        raise UserError(f"{path} is missing; pass a recordings folder written by the session "
                        "runner (session.json + results.csv).")
    try:
        session = json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as err:
        raise UserError(f"{path} is not UTF-8 text (byte {err.start}: {err.reason}); regenerate it "
                        "with `leapt-study run`.") from None
    except json.JSONDecodeError as err:
        raise UserError(f"{path} is not valid JSON ({err}); fix or regenerate it.") from err
    except OSError as err:
        raise UserError(f"{path} cannot be read ({err.strerror}); check its permissions.") from None
    _check_fields(session, SESSION_FIELDS, path, "")
    for key in ("tasks", "methods", "participants"):
        if not session[key]:
            raise _field_error(path, "", key, "a non-empty list")
    ids = []
    for i, p in enumerate(session["participants"]):
        _check_fields(p, PARTICIPANT_FIELDS, path, f"participants[{i}].")
        if p["kind"] not in ("scripted", "replay"):
            raise _field_error(path, f"participants[{i}].", "kind", "'scripted' or 'replay'")
        if sorted(p["task_order"]) != sorted(session["tasks"]):
            raise _field_error(path, f"participants[{i}].", "task_order",
                               "an ordering of 'tasks'")
        ids.append(p["id"])
    if len(set(ids)) != len(ids):
        raise _field_error(path, "participants[].", "id", "unique")
    return session


def load_results(folder: Path, session: dict[str, Any]) -> pd.DataFrame:
    """Read `results.csv` and check it against the manifest (columns, labels, balance)."""
    path = folder / "results.csv"
    if not path.is_file():
        raise UserError(f"{path} is missing; the session runner writes it next to session.json.")
    try:
        df = pd.read_csv(path, dtype={"participant": str, "task": str, "method": str,
                                      "measure": str})
    except UnicodeDecodeError as err:
        raise UserError(f"{path} is not UTF-8 text (byte {err.start}: {err.reason}); regenerate it "
                        "with `leapt-study run`.") from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError) as err:
        reason = " ".join(str(err).split())
        raise UserError(f"{path} is not a readable CSV ({reason}); regenerate it.") from err
    except OSError as err:
        raise UserError(f"{path} cannot be read ({err.strerror}); check its permissions.") from None
    missing = [c for c in COLUMNS if c not in df.columns]
    if missing:
        raise UserError(f"{path} lacks column(s) {', '.join(missing)}; it needs "
                        f"{', '.join(COLUMNS)}.")
    value = pd.to_numeric(df["value"], errors="coerce")
    if value.isna().any() or not np.isfinite(value).all():
        row = int(np.flatnonzero(~np.isfinite(value.fillna(np.inf).to_numpy()))[0]) + 2
        raise UserError(f"{path}: column 'value' has a missing or non-numeric value on line "
                        f"{row}; every value must be a finite number.")
    df["value"] = value.astype(float)
    _check_labels(df, session, path)
    _check_balance(df, session, path)
    return df


def _check_labels(df: pd.DataFrame, session: dict[str, Any], path: Path) -> None:
    """Participants, tasks and methods in the table must be those of the manifest."""
    known = {"participant": [p["id"] for p in session["participants"]],
             "task": session["tasks"], "method": session["methods"]
             + ([ROBOT_METHOD] if "conditions" in session else [])}  # the robot's own measures
    for col, allowed in known.items():
        extra = sorted(set(df[col].astype(str)) - set(map(str, allowed)))
        if extra:
            raise UserError(f"{path}: column '{col}' has {', '.join(extra[:3])} which "
                            f"session.json does not list; add it to the manifest or remove "
                            "those rows.")


def _check_balance(df: pd.DataFrame, session: dict[str, Any], path: Path) -> None:
    """Every participant x task x method has the dependent variable."""
    dv = df[df["measure"] == session["dv"]]
    if dv.empty:
        raise UserError(f"{path}: column 'measure' never equals '{session['dv']}' (the 'dv' of "
                        "session.json); record it or fix the manifest.")
    have = set(zip(dv["participant"], dv["task"], dv["method"], strict=True))
    for p in session["participants"]:
        for t in session["tasks"]:
            for m in session["methods"]:
                if (p["id"], t, m) not in have:
                    raise UserError(
                        f"{path} is unbalanced: participant '{p['id']}' has no "
                        f"'{session['dv']}' rows for task '{t}', method '{m}'; rerun that "
                        "block or remove the participant from session.json.")


# --------------------------------------------------------------------------- analysis


def method_order(methods: list[str]) -> list[str]:
    """The manifest's methods in the paper's display order (unknown ones last)."""
    rank = {m: i for i, m in enumerate(METHODS)}
    return sorted(methods, key=lambda m: (rank.get(m, len(METHODS)), methods.index(m)))


def dv_table(df: pd.DataFrame, dv: str) -> pd.DataFrame:
    """The DV per participant x task x method: mean over episodes and steps."""
    sub = df[df["measure"] == dv]
    return sub.groupby(["participant", "task", "method"], sort=False)["value"].mean().reset_index()


def analyze_task(dv: pd.DataFrame, task: str, methods: list[str], source: str,
                 padjust: str = "bonf") -> RMAnalysis:
    """The repeated-measures analysis of one task."""
    sub = dv[dv["task"] == task]
    return analyze(sub, "value", "method", "participant", order=methods, padjust=padjust,
                   source=source)


def step_curves(df: pd.DataFrame, task: str, measure: str) -> pd.DataFrame:
    """Mean and 95% CI over participants per method x step (episodes averaged first)."""
    sub = df[(df["task"] == task) & (df["measure"] == measure)]
    per = sub.groupby(["method", "step", "participant"])["value"].mean().reset_index()
    out = []
    for (m, s), g in per.groupby(["method", "step"]):
        v = g["value"].to_numpy(float)
        n, mean = len(v), float(v.mean())
        half = float(sps.t.ppf(0.975, n - 1) * v.std(ddof=1) / math.sqrt(n)) if n > 1 else 0.0
        out.append({"method": m, "step": s, "n": n, "mean": mean, "lo": mean - half,
                    "hi": mean + half})
    return pd.DataFrame(out)


# --------------------------------------------------------------------------- figures


def _png(fig: plt.Figure) -> bytes:
    """Render and close a figure."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def box_figure(res: RMAnalysis, title: str, ylabel: str) -> bytes:
    """Box plot per method, each participant's paired points, brackets for significant pairs."""
    wide = res.prepared.wide
    conds = list(wide.columns)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    ax.boxplot([wide[c].to_numpy() for c in conds], positions=range(len(conds)), widths=0.5,
               showfliers=False, medianprops={"color": "black"})
    rng = np.random.default_rng(0)
    jitter = rng.uniform(-0.08, 0.08, size=wide.shape)
    xs = np.arange(len(conds)) + jitter
    for i in range(wide.shape[0]):
        ax.plot(xs[i], wide.iloc[i].to_numpy(), color="0.6", lw=0.7, alpha=0.6, zorder=1)
    for j in range(len(conds)):
        ax.scatter(xs[:, j], wide.iloc[:, j], s=14, color=names.hex_colour(conds[j], j), zorder=2)
    _brackets(ax, res, conds, float(np.nanmax(wide.to_numpy())), float(np.ptp(wide.to_numpy())))
    ax.set_xticks(range(len(conds)), [display(c) for c in conds])
    ax.set_ylabel(f"{display(ylabel)} (participant mean)")
    ax.set_title(title)
    return _png(fig)


def _brackets(ax: plt.Axes, res: RMAnalysis, conds: list[str], top: float, span: float) -> None:
    """Stacked significance brackets for the pairs significant after adjustment."""
    step = 0.11 * (span or 1.0)
    level = top + step
    for c in sorted((c for c in res.posthoc if c.significant),
                    key=lambda c: abs(conds.index(c.b) - conds.index(c.a))):
        x1, x2 = conds.index(c.a), conds.index(c.b)
        ax.plot([x1, x1, x2, x2], [level, level + step / 3, level + step / 3, level], c="black",
                lw=0.9)
        ax.text((x1 + x2) / 2, level + step / 3, apa.stars(c.p_adj), ha="center", va="bottom",
                fontsize=8)
        level += step


def curve_figure(df: pd.DataFrame, task: str, methods: list[str], title: str) -> bytes | None:
    """Per-step KL curves (mean +- 95% CI over participants) for each recorded KL measure."""
    measures = [m for m in CURVE_MEASURES if (df["measure"] == m).any()]
    if not measures:
        return None
    fig, axes = plt.subplots(1, len(measures), figsize=(5.2 * len(measures), 3.6), squeeze=False)
    for ax, meas in zip(axes[0], measures, strict=True):
        cur = step_curves(df, task, meas)
        for j, m in enumerate(methods):
            c = cur[cur["method"] == m].sort_values("step")
            color = names.hex_colour(m, j)
            ax.plot(c["step"], c["mean"], color=color, label=display(m))
            ax.fill_between(c["step"], c["lo"], c["hi"], color=color, alpha=0.2, lw=0)
        ax.set_xlabel("step")
        ax.set_ylabel(display(meas))
        ax.set_title(f"{title}: {display(meas)}")
    axes[0][0].legend(fontsize=8)
    return _png(fig)


# --------------------------------------------------------------------------- document model


@dataclass
class Block:
    """One piece of the report: heading, para, table, image, code or rrd list."""

    kind: str
    text: str = ""
    level: int = 2
    headers: list[str] | None = None
    rows: list[list[str]] | None = None
    png: bytes | None = None
    name: str = ""


def recording_problems(session: dict[str, Any], folder: Path) -> list[str]:
    """The participants' recordings that are missing or empty (the report still links them)."""
    problems = []
    for p in session["participants"]:
        if p.get("recording") is None:  # record = "none": nothing to link
            continue
        path = folder / p["recording"]
        if not path.is_file():
            problems.append(f"{path} is missing")
        elif path.stat().st_size == 0:
            problems.append(f"{path} is empty (0 bytes)")
    return problems


def _design_blocks(session: dict[str, Any], methods: list[str], folder: Path) -> list[Block]:
    """Design, counterbalancing and participants."""
    orders: dict[str, int] = {}
    for p in session["participants"]:
        key = " → ".join(display(t) for t in p["task_order"])
        orders[key] = orders.get(key, 0) + 1
    kinds = pd.Series([p["kind"] for p in session["participants"]]).value_counts()
    return [
        Block("heading", "Design and counterbalancing"),
        Block("para", f"Within-subject design: {len(session['participants'])} participants × "
              f"{len(session['tasks'])} tasks × {len(methods)} methods "
              f"({', '.join(display(m) for m in methods)}), "
              f"{session['episodes_per_task']} episode(s) per task and method. Dependent "
              f"variable: {session['dv']} (KL between predicted and actual human belief), "
              "averaged over episodes and steps per participant, task and method. Protocol "
              f"{session['protocol_file']} (sha256 {session['protocol_sha256'][:12]}…), code "
              f"{session['code_version']}, created {session['created']}."),
        Block("table", headers=["Task order", "Participants"],
              rows=[[k, str(v)] for k, v in orders.items()]),
        Block("heading", "Participants"),
        Block("para", ", ".join(f"{v} {k}" for k, v in kinds.items()) + "."),
        *_problem_blocks(recording_problems(session, folder)),
        *_recording_blocks(session, folder),
    ]


MAX_LISTED = 24  # participants listed with their recordings; a large study lists the first ones


def _problem_blocks(problems: list[str]) -> list[Block]:
    """One warning per unusable recording, or one summary when there are many."""
    fix = "its link below does not open a session (rerun that participant, or restore the file)"
    if len(problems) <= 3:
        return [Block("para", f"Warning: recording {w}; {fix}.") for w in problems]
    return [Block("para", f"Warning: {len(problems)} recordings are unusable ({'; '.join(problems[:3])}; …); "
                  f"each {fix.removeprefix('its ')}.")]


def _recording_blocks(session: dict[str, Any], folder: Path) -> list[Block]:
    """The participants' recordings with the command that opens each, at most MAX_LISTED of them."""
    people = [p for p in session["participants"] if p.get("recording") is not None]
    if not people:
        return [Block("para", f"No recordings: the protocol sets record = \"{session.get('record', 'none')}\"; "
                      "results.csv holds every measure.")]
    blocks = [Block("rrd", headers=["ID", "Kind", "Task order", "Seed", "Recording", "Open with"],
                    rows=[[p["id"], p["kind"], " → ".join(p["task_order"]), str(p["seed"]),
                           p["recording"], str(folder / p["recording"])] for p in people[:MAX_LISTED]])]
    if len(people) > MAX_LISTED:
        blocks.append(Block("para", f"… and {len(people) - MAX_LISTED} more recordings in {folder} "
                            "(session.json lists every participant with its recording)."))
    return blocks


def _task_blocks(df: pd.DataFrame, res: RMAnalysis, task: str, methods: list[str],
                 dv_name: str) -> list[Block]:
    """Descriptives, omnibus, sphericity, post-hocs and figures of one task."""
    title = display(task)
    blocks = [
        Block("heading", title),
        Block("heading", "Descriptives", level=3),
        Block("table", headers=apa.DESCRIPTIVE_HEADERS, rows=apa.descriptive_rows(res, names.DISPLAY)),
        Block("heading", "Repeated-measures ANOVA", level=3),
        Block("para", f"{title}: {apa.omnibus_line(res)}."),
        Block("para", f"Sphericity: {apa.sphericity_line(res)}"),
        *(Block("para", f"Note: {n}") for n in res.prepared.notes),
        Block("heading", f"Post-hoc paired t-tests ({res.padjust}-adjusted, α = .05)", level=3),
        Block("table", headers=apa.POSTHOC_HEADERS, rows=apa.posthoc_rows(res, names.DISPLAY)),
        Block("para", f"Non-parametric check: Friedman {apa.friedman_line(res)}."),
        Block("image", f"{title}: participant means per method (lines join each participant; "
              "brackets mark adjusted p < .05)", png=box_figure(res, title, dv_name),
              name=f"{task}_box.png"),
    ]
    curves = curve_figure(df, task, methods, title)
    if curves is not None:
        blocks.append(Block("image", f"{title}: per-step KL, mean ± 95% CI over participants",
                            png=curves, name=f"{task}_kl_steps.png"))
    return blocks


def _answer_blocks(df: pd.DataFrame, task: str, methods: list[str], dv_name: str) -> list[Block]:
    """The DV by the participant's answer (study.analysis.answers); none for results without the dialogue."""
    if not answers.has_dialogue(df):
        return []
    return [Block("heading", "By the participant's answer", level=3),
            Block("para", f"Mean {dv_name} per step, by what the participant had just answered "
                  "(descriptive; steps are not independent)."),
            Block("table", headers=["Step", "Steps", *(display(m) for m in methods)],
                  rows=answers.by_answer(df, task, dv_name, methods))]


def _verdict(res: RMAnalysis) -> str:
    """A short sphericity verdict for the summary table."""
    s = res.sphericity
    if not s.testable:
        return "not testable (GG applied)"
    if s.violated:
        return f"violated (Mauchly {apa.p_value(s.p)}, GG applied)"
    return f"assumed (Mauchly {apa.p_value(s.p)})"


def build_blocks(folder: Path, padjust: str = "bonf") -> tuple[str, list[Block]]:
    """Load, validate and analyse a recordings folder into report blocks."""
    session = load_session(folder)
    df = load_results(folder, session)
    methods = method_order(list(session["methods"]))
    dv = dv_table(df, session["dv"])
    source = str(folder / "results.csv")
    # A task whose data cannot be analysed (e.g. no variance) is reported as such, with the
    # reason, while the other tasks are still analysed: the report never silently drops one.
    results: dict[str, RMAnalysis | str] = {}
    for t in session["tasks"]:
        try:
            results[t] = analyze_task(dv, t, methods, source, padjust)
        except UserError as err:
            results[t] = str(err)
    blocks = [Block("heading", "Summary"),
              Block("table", headers=["Task", "Omnibus (repeated-measures ANOVA)", "Sphericity"],
                    rows=[[display(t), apa.omnibus_line(r), _verdict(r)] if not isinstance(r, str)
                          else [display(t), f"not analysed: {r}", "—"] for t, r in results.items()])]
    blocks += _design_blocks(session, methods, folder)
    for task, res in results.items():
        if isinstance(res, str):
            blocks += [Block("heading", display(task)), Block("para", f"Not analysed: {res}")]
        else:
            blocks += _task_blocks(df, res, task, methods, session["dv"])
        blocks += _answer_blocks(df, task, methods, session["dv"])
    blocks += query_policy_blocks(df, session, methods, source, padjust)
    return f"{TITLE}: {session['study']}", blocks


# --------------------------------------------------------------------------- query policies

ROBOT_METHOD = names.ROBOT_ROWS  # rows of the robot's behaviour (study.session.query_policy)
POLICY_MEASURES = (("useless_queries", "useless queries (answered nothing / cannot see)"),
                   ("queries_asked", "queries asked"),
                   ("correct_action", "correct final action (share)"),
                   ("steps_to_act", "steps until the robot acts on one hypothesis (T if never)"))
TARGET_TOLERANCE = 0.10  # issue 15: the model-driven policy within 10 % of the Bayes-driven one


def _condition_roles(session: dict[str, Any]) -> dict[str, str]:
    """Which condition is the scripted, the model-driven and the Bayes-driven policy."""
    roles: dict[str, str] = {}
    for c in session.get("conditions", []):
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


def _wide(df: pd.DataFrame, task: str, measure: str, conditions: list[str]) -> pd.DataFrame:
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


def _target_rows(df: pd.DataFrame, task: str, conditions: list[str], results: dict[str, RMAnalysis],
                 roles: dict[str, str]) -> list[list[str]]:
    """Issue 15's targets for one task: fewer useless queries than scripted (significant), not
    worse on correct actions, within 10 % of the Bayes-driven policy on every measure."""
    rows = []
    s, m, b = roles.get("scripted"), roles.get("model"), roles.get("bayes")
    for measure, lower, text in (("useless_queries", True, "asks fewer useless queries than"),
                                 ("correct_action", False, "is not worse on correct actions than")):
        wide = _wide(df, task, measure, conditions)
        if not (s and m) or s not in wide or m not in wide or wide.empty:
            continue
        diff, p, kind = _paired(results.get(measure), wide, m, s)
        ok = (diff < 0 and p < 0.05) if lower else not (diff < 0 and p < 0.05)
        rows.append([f"{m} {text} {s}", f"M diff {apa.num(diff, 3)}, p ({kind}) {apa.p_cell(p)}",
                     "met" if ok else "missed"])
    if m and b:
        for measure, _ in POLICY_MEASURES:
            wide = _wide(df, task, measure, conditions)
            if m not in wide or b not in wide or wide.empty:
                continue
            mm, mb = float(wide[m].mean()), float(wide[b].mean())
            gap = mm - mb
            rel = abs(gap) / abs(mb) if abs(mb) > 1e-12 else (0.0 if abs(gap) < 1e-12 else math.inf)
            rows.append([f"{m} within 10 % of {b}: {measure}",
                         f"{apa.num(mm, 3)} vs {apa.num(mb, 3)} (gap {apa.num(gap, 3)}, "
                         f"{'∞' if math.isinf(rel) else f'{100 * rel:.0f} %'})",
                         "met" if rel <= TARGET_TOLERANCE else "missed"])
    return rows


def query_policy_blocks(df: pd.DataFrame, session: dict[str, Any], methods: list[str], source: str,
                        padjust: str = "bonf") -> list[Block]:
    """The "Query policies" section (sessions with a query design): per task, the robot's
    per-episode measures by condition and human pose, a one-way repeated-measures ANOVA over the
    policy conditions for each measure (and for each method's final robot-belief KL), and the
    issue-15 targets."""
    if "conditions" not in session or "condition" not in df.columns:
        return []
    conditions = [c["id"] for c in session["conditions"]]
    labels = {c["id"]: c.get("label", c["id"]) for c in session["conditions"]}
    blocks = [Block("heading", "Query policies"),
              Block("para", "Robot query policy as a within-subject factor: "
                    + ", ".join(f"{c} = {labels[c]}" for c in conditions)
                    + ". Per-episode measures, averaged per participant over episodes (and human poses); "
                    "one-way repeated-measures ANOVA over the policy conditions with the same machinery as "
                    f"above ({padjust}-adjusted paired post-hocs). Formula: docs/MODELS.md, \"Query policies\".")]
    if len(conditions) < 2:
        return blocks + [Block("para", "Only one policy condition: nothing to compare.")]
    roles = _condition_roles(session)
    robot = df[df["method"] == ROBOT_METHOD]
    for task in session["tasks"]:
        title = display(task)
        blocks.append(Block("heading", f"{title}: query policies"))
        sub = robot[robot["task"] == task]
        if sub.empty:
            blocks.append(Block("para", "No per-episode measures for this task."))
            continue
        cell = sub.pivot_table(index=["condition", "human_pose"], columns="measure", values="value", aggfunc="mean")
        shown = [m for m, _ in POLICY_MEASURES if m in cell.columns]
        blocks.append(Block("table", headers=["Condition", "Human pose", *shown],
                            rows=[[c, str(pose), *(apa.num(float(cell.loc[(c, pose), m]), 2) for m in shown)]
                                  for c in conditions for pose in sorted(set(sub["human_pose"].astype(str)))
                                  if (c, pose) in cell.index]))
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
                       Block("para", f"{title}, {measure}: {apa.omnibus_line(res)}."),
                       Block("table", headers=apa.POSTHOC_HEADERS, rows=apa.posthoc_rows(res, labels))]
        lines = []
        for m in methods:
            try:
                res = policy_analysis(df, task, "final_robot_belief_kl", conditions, source, padjust, method=m)
            except UserError as err:
                lines.append([display(m), f"not analysed: {err}", ""])
                continue
            means = ", ".join(f"{d.condition} {apa.num(d.mean, 3)}" for d in res.descriptives)
            lines.append([display(m), means, apa.omnibus_line(res)])
        blocks += [Block("heading", f"{title}: final robot-belief KL by policy, per method", level=3),
                   Block("table", headers=["Method", "M per condition", "Policy effect (RM-ANOVA)"], rows=lines)]
        targets = _target_rows(df, task, conditions, results, roles)
        if targets:
            blocks += [Block("heading", f"{title}: targets (issue 15)", level=3),
                       Block("table", headers=["Target", "Measured", "Verdict"], rows=targets)]
    return blocks


# --------------------------------------------------------------------------- rendering


def render_markdown(title: str, blocks: list[Block], fig_dir: str, out: Path) -> str:
    """The report as markdown; figures are written as PNGs under out/fig_dir."""
    lines = [f"# {title}", ""]
    for b in blocks:
        if b.kind == "heading":
            lines += ["#" * b.level + " " + b.text, ""]
        elif b.kind == "para":
            lines += [b.text, ""]
        elif b.kind == "table":
            lines += [apa.markdown_table(b.headers or [], b.rows or []), ""]
        elif b.kind == "rrd":
            rows = [r[:4] + [f"[{r[4]}]({_rel(r[5], out)})", f"`rerun {r[5]}`"]
                    for r in (b.rows or [])]
            lines += [apa.markdown_table(b.headers or [], rows), ""]
        elif b.kind == "image" and b.png is not None:
            (out / fig_dir).mkdir(parents=True, exist_ok=True)
            atomic_write(out / fig_dir / b.name, b.png)
            lines += [f"![{b.text}]({fig_dir}/{b.name})", "", f"*{b.text}*", ""]
    return "\n".join(lines)


def _rel(path: str, out: Path) -> str:
    """A link to `path` relative to the output folder (a file:// URI across drives)."""
    try:
        return Path(os.path.relpath(Path(path).resolve(), out.resolve())).as_posix()
    except ValueError:
        return Path(path).resolve().as_uri()


CSS = """body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:1080px;
margin:24px auto;padding:0 16px;color:#222;line-height:1.45}
h1{font-size:1.6em;border-bottom:2px solid #444}h2{margin-top:1.6em;border-bottom:1px solid #ccc}
table{border-collapse:collapse;margin:8px 0 14px;font-size:.9em}
th,td{border:1px solid #ccc;padding:3px 8px;text-align:left}th{background:#f2f2f2}
code{background:#f5f5f5;padding:1px 4px;border-radius:3px}
figure{margin:10px 0}figcaption{font-size:.85em;color:#555}img{max-width:100%}"""


def _html_table(headers: list[str], rows: list[list[str]], raw: bool = False) -> str:
    """An HTML table; cells are escaped unless `raw`."""
    esc = (lambda s: s) if raw else html.escape
    head = "".join(f"<th>{html.escape(h)}</th>" for h in headers)
    body = "".join("<tr>" + "".join(f"<td>{esc(c)}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def render_html(title: str, blocks: list[Block], out: Path) -> str:
    """The report as one self-contained HTML page (figures base64-embedded)."""
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
             f"<title>{html.escape(title)}</title><style>{CSS}</style></head><body>",
             f"<h1>{html.escape(title)}</h1>"]
    for b in blocks:
        if b.kind == "heading":
            parts.append(f"<h{b.level}>{html.escape(b.text)}</h{b.level}>")
        elif b.kind == "para":
            parts.append(f"<p>{html.escape(b.text)}</p>")
        elif b.kind == "table":
            parts.append(_html_table(b.headers or [], b.rows or []))
        elif b.kind == "rrd":
            rows = [[html.escape(c) for c in r[:4]]
                    + [f"<a href='{html.escape(_rel(r[5], out))}'>{html.escape(r[4])}</a>",
                       f"<code>rerun {html.escape(r[5])}</code>"] for r in (b.rows or [])]
            parts.append(_html_table(b.headers or [], rows, raw=True))
        elif b.kind == "image" and b.png is not None:
            data = base64.b64encode(b.png).decode("ascii")
            parts.append(f"<figure><img alt='{html.escape(b.text)}' "
                         f"src='data:image/png;base64,{data}'><figcaption>"
                         f"{html.escape(b.text)}</figcaption></figure>")
    parts.append("</body></html>")
    return "\n".join(parts)


def write_report(folder: str | Path, out: str | Path | None = None,
                 padjust: str = "bonf") -> tuple[Path, Path]:
    """Write report.md (+ figures/) and report.html for a recordings folder."""
    folder = Path(folder)
    if not folder.is_dir():
        raise UserError(f"{folder} is not a folder; pass the recordings folder of a session.")
    out_dir = Path(out) if out else folder
    check_output_dir(out_dir, "--out")
    title, blocks = build_blocks(folder, padjust)
    _check_targets(out_dir, [b.name for b in blocks if b.kind == "image" and b.png is not None])
    out_dir.mkdir(parents=True, exist_ok=True)
    md = out_dir / "report.md"
    text = render_markdown(title, blocks, "figures", out_dir)
    page = out_dir / "report.html"
    atomic_write(page, render_html(title, blocks, out_dir))
    atomic_write(md, text)  # last: a report.md of ours vouches for the figures beside it
    return md, page


def _ours(path: Path, marker: str) -> bool:
    """True when `path` starts (within 4 KiB) with what an earlier report wrote."""
    try:
        with open(path, "rb") as f:
            return marker.encode("utf-8") in f.read(4096)
    except OSError:
        return False


def _check_targets(out_dir: Path, figures: list[str]) -> None:
    """Refuse to overwrite a report.md, report.html or figure that no earlier report wrote."""
    md, page = out_dir / "report.md", out_dir / "report.html"
    targets = [(md, _ours(md, f"# {TITLE}")), (page, _ours(page, f"<title>{TITLE}"))]
    md_ours = md.is_file() and targets[0][1]
    targets += [(out_dir / "figures" / name, md_ours) for name in figures]
    for path, ours in targets:
        if path.is_dir() or (path.exists() and not ours):
            raise UserError(f"{path} exists and was not written by `leapt-study report`; nothing was "
                            "changed; move it away or pass another --out folder.")
