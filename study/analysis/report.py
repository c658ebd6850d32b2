"""The human-study report: `report.md` and a self-contained `report.html` from a recordings folder.

A recordings folder holds `session.json` (the manifest), `results.csv` (tidy:
study, participant, task, method, episode, step, measure, value) and one `.rrd` per
participant. The report only links the `.rrd` files; it never opens them.

This module assembles the report (summary, design, one section per task) and writes it; the
parts live in `report_load` (reading the folder), `report_figures`, `report_policy` (the
"Query policies" section) and `report_render` (`Block`, markdown and HTML).
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from study import names
from study.analysis import answers, apa
from study.analysis.report_figures import box_figure, curve_figure
from study.analysis.report_load import load_results, load_session, recording_problems
from study.analysis.report_policy import query_policy_blocks
from study.analysis.report_render import Block, render_html, render_markdown
from study.analysis.rm_results import RMAnalysis
from study.analysis.stats import analyze
from study.errors import UserError
from study.manifest import SessionManifest
from study.outputs import atomic_write, check_output_dir

METHODS, display = names.METHODS, names.display
TITLE = "LEAPT human study report"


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


# --------------------------------------------------------------------------- sections


def _design_blocks(session: SessionManifest, methods: list[str], folder: Path) -> list[Block]:
    """Design, counterbalancing and participants."""
    orders: dict[str, int] = {}
    for p in session.participants:
        key = " → ".join(display(t) for t in p.task_order)
        orders[key] = orders.get(key, 0) + 1
    kinds = pd.Series([p.kind for p in session.participants]).value_counts()
    return [
        Block("heading", "Design and counterbalancing"),
        Block("para", f"Within-subject design: {len(session.participants)} participants × "
              f"{len(session.tasks)} tasks × {len(methods)} methods "
              f"({', '.join(display(m) for m in methods)}), "
              f"{session.episodes_per_task} episode(s) per task and method. Dependent "
              f"variable: {session.dv} (KL between predicted and actual human belief), "
              "averaged over episodes and steps per participant, task and method. Protocol "
              f"{session.protocol_file} (sha256 {session.protocol_sha256[:12]}…), code "
              f"{session.code_version}, created {session.created}."),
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


def _recording_blocks(session: SessionManifest, folder: Path) -> list[Block]:
    """The participants' recordings with the command that opens each, at most MAX_LISTED of them."""
    people = [p for p in session.participants if p.recording is not None]
    if not people:
        return [Block("para", f"No recordings: the protocol sets record = \"{session.record}\"; "
                      "results.csv holds every measure.")]
    blocks = [Block("rrd", headers=["ID", "Kind", "Task order", "Seed", "Recording", "Open with"],
                    rows=[[p.id, p.kind, " → ".join(p.task_order), str(p.seed),
                           p.recording, str(folder / p.recording)] for p in people[:MAX_LISTED]])]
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
    methods = method_order(list(session.methods))
    dv = dv_table(df, session.dv)
    source = str(folder / "results.csv")
    # A task whose data cannot be analysed (e.g. no variance) is reported as such, with the
    # reason, while the other tasks are still analysed: the report never silently drops one.
    results: dict[str, RMAnalysis | str] = {}
    for t in session.tasks:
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
            blocks += _task_blocks(df, res, task, methods, session.dv)
        blocks += _answer_blocks(df, task, methods, session.dv)
    blocks += query_policy_blocks(df, session, methods, source, padjust)
    return f"{TITLE}: {session.study}", blocks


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
