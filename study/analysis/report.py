"""The human-study report: `report.md` and a self-contained `report.html` from a recordings folder.

A recordings folder holds `session.json` (the manifest), `results.csv` (tidy:
study, participant, task, method, episode, step, measure, value) and one `.rrd` per
participant. The report only links the `.rrd` files; it never opens them.

This module assembles the report (summary, design, one section per task) and writes it; the
parts live in `report_load` (reading the folder), `report_figures`, `report_policy` (the
"Query policies" section), `report_render` (`Block`, numbering, markdown and HTML) and
`bootstrap` (the CIs of a KL). Every table and figure is numbered and captioned; the prose and
tables name methods, measures and tasks by their display names (`study.names.display`).
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from study import names
from study.analysis import answers, apa
from study.analysis.bootstrap import METHOD_TEXT, bootstrap_ci, is_kl
from study.analysis.mixed import MixedFit
from study.analysis.report_figures import MARKER, FigureFiles, box_figure, curve_figure
from study.analysis.report_load import load_results, load_session, load_trials, recording_problems
from study.analysis.report_mixed import fit_task, methods_blocks, mixed_blocks, omnibus_line
from study.analysis.report_policy import query_policy_section
from study.analysis.report_render import (
    Block,
    number_blocks,
    render_html,
    render_markdown,
    svg_name,
)
from study.analysis.rm_results import RMAnalysis
from study.analysis.stats import analyze
from study.errors import UserError
from study.manifest import SessionManifest
from study.outputs import atomic_write, check_output_dir

METHODS, display = names.METHODS, names.display
TITLE = "LEAPT human study report"
PADJUST_NAMES = apa.PADJUST_NAMES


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
              f"variable: {display(session.dv)} (KL between predicted and actual human belief), "
              "averaged over episodes and steps per participant, task and method. Protocol "
              f"{session.protocol_file} (sha256 {session.protocol_sha256[:12]}…), code "
              f"{session.code_version}, created {session.created}."),
        Block("table", headers=["Task order", "Participants"],
              rows=[[k, str(v)] for k, v in orders.items()], caption="Task orders (counterbalancing)"),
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
                    rows=[[p.id, p.kind, " → ".join(display(t) for t in p.task_order), str(p.seed),
                           p.recording, str(folder / p.recording)] for p in people[:MAX_LISTED]],
                    caption="Participants and their recordings")]
    if len(people) > MAX_LISTED:
        blocks.append(Block("para", f"… and {len(people) - MAX_LISTED} more recordings in {folder} "
                            "(session.json lists every participant with its recording)."))
    return blocks


def _descriptive_rows(res: RMAnalysis, task: str, dv: str) -> list[list[str]]:
    """The descriptives table; for a KL the 95% CI is the seeded percentile bootstrap over
    participants (study.analysis.bootstrap), which cannot reach below 0."""
    rows = apa.descriptive_rows(res, names.DISPLAY)
    if is_kl(dv):
        wide = res.prepared.wide
        for row, d in zip(rows, res.descriptives, strict=True):
            lo, hi = bootstrap_ci(wide[d.condition].to_numpy(float), f"{task}/{dv}/{d.condition}")
            row[4] = f"[{apa.num(lo, 3)}, {apa.num(hi, 3)}]"
    return rows


def _ci_note(dv: str) -> str:
    """How the descriptives' CIs are computed."""
    if is_kl(dv):
        return f"95% CI: {METHOD_TEXT}; a KL cannot be negative, so no interval reaches below 0."
    return "95% CI: t interval of the mean over participants."


def _stats_blocks(res: RMAnalysis, task: str, dv_name: str) -> list[Block]:
    """Descriptives, omnibus, sphericity and post-hocs of one task."""
    title, dv = display(task), display(dv_name)
    adjust = PADJUST_NAMES.get(res.padjust, res.padjust)
    k = len(res.descriptives)
    return [
        Block("heading", "Descriptives", level=3),
        Block("table", headers=["Method", *apa.DESCRIPTIVE_HEADERS[1:]],
              rows=_descriptive_rows(res, task, dv_name),
              caption=f"{title}: {dv} per method (participant means over episodes and steps)",
              note=f"n = participants; M and SD of the participant means. {_ci_note(dv_name)}"),
        Block("heading", "Repeated-measures ANOVA", level=3),
        Block("para", f"{title}: {apa.omnibus_line(res)}."),
        Block("para", f"Sphericity: {apa.sphericity_line(res)}"),
        *(Block("para", f"Note: {n}") for n in res.prepared.notes),
        Block("heading", f"Post-hoc paired t-tests ({adjust}-adjusted, α = .05)", level=3),
        Block("table", headers=apa.POSTHOC_HEADERS, rows=apa.posthoc_rows(res, names.DISPLAY, graded=True),
              caption=f"{title}: post-hoc paired t-tests of {dv} between methods",
              note=f"M diff = mean of the first method minus the second, with the unadjusted 95% t CI of "
                   f"the difference (a difference of KLs can be negative); p adjusted by {adjust} over "
                   f"the {k * (k - 1) // 2} pairs; d_z = M diff / SD of the differences; BF10 = JZS "
                   "Bayes factor (r = 0.707), its reading as under Statistical methods. "
                   f"{apa.star_note('adjusted p')}."),
        Block("para", f"Non-parametric check: Friedman {apa.friedman_line(res)}."),
    ]


SCALE_TEXT = {"symlog": "symmetric-logarithmic (linear near 0, logarithmic above), as the methods differ "
                        "by a factor of 10 or more and some values are 0",
              "log": "logarithmic, as the methods differ by a factor of 10 or more",
              "linear": "linear from 0"}


def _scale_text(scales: tuple[tuple[str, str], ...]) -> str:
    """What the y axes of a figure are, in words (per panel where they differ)."""
    kinds = {kind for _, kind in scales}
    if len(kinds) == 1:
        return f"The y axis is {SCALE_TEXT[kinds.pop()]}."
    return " ".join(f"In the {panel} panel the y axis is {SCALE_TEXT[kind]}." for panel, kind in scales)


def _figure_blocks(df: pd.DataFrame, res: RMAnalysis, task: str, methods: list[str],
                   dv_name: str) -> list[Block]:
    """The box plot and the per-step KL curves of one task."""
    title, adjust = display(task), PADJUST_NAMES.get(res.padjust, res.padjust)
    box: FigureFiles = box_figure(res, dv_name)
    signif = any(c.significant for c in res.posthoc)
    brackets = (f"Brackets join the methods that differ after {adjust} adjustment; "
                f"{apa.star_note('adjusted p')}." if signif
                else f"No pair of methods differs after {adjust} adjustment (adjusted p ≥ .05).")
    blocks = [Block("image", png=box.png, svg=box.svg, name=f"{task}_box.png",
                    caption=f"{title}: {display(dv_name)} per method (participant means)",
                    note="Boxes show the median and quartiles, whiskers reach 1.5 × IQR; each point is "
                         "a participant and lines join a participant's methods. "
                         f"{_scale_text(box.scales)} {brackets}")]
    curves = curve_figure(df, task, methods)
    if curves is not None:
        blocks.append(Block("image", png=curves.png, svg=curves.svg, name=f"{task}_kl_steps.png",
                            caption=f"{title}: KL per step of the episode, by method",
                            note="Lines: mean over participants (episodes averaged first); bands: 95% "
                                 f"CI, {METHOD_TEXT}, so no band reaches below 0. "
                                 f"{_scale_text(curves.scales)}"))
    return blocks


def _task_blocks(df: pd.DataFrame, res: RMAnalysis, mixed: MixedFit | str, task: str,
                 methods: list[str], dv_name: str) -> list[Block]:
    """Descriptives, omnibus, sphericity, post-hocs, the mixed model and figures of one task."""
    return [Block("heading", display(task)), *_stats_blocks(res, task, dv_name),
            *mixed_blocks(res, mixed, task, dv_name), *_figure_blocks(df, res, task, methods, dv_name)]


def _mixed_cell(fit: MixedFit | str) -> str:
    """The mixed model's omnibus test for the summary table."""
    return "not fitted" if isinstance(fit, str) else omnibus_line(fit)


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
    trials = load_trials(folder, session)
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
    mixed = {t: fit_task(df, t, methods, session.dv, padjust) for t, r in results.items()
             if not isinstance(r, str)}
    blocks = [Block("heading", "Summary"),
              Block("table", headers=["Task", "Omnibus (repeated-measures ANOVA)", "Sphericity",
                                      "Omnibus (mixed model)"],
                    rows=[[display(t), apa.omnibus_line(r), _verdict(r), _mixed_cell(mixed[t])]
                          if not isinstance(r, str) else [display(t), f"not analysed: {r}", "—", "—"]
                          for t, r in results.items()],
                    caption=f"Effect of the method on {display(session.dv)}, per task",
                    note="One-way repeated-measures ANOVA over the methods on the participant means; "
                         "GG = Greenhouse–Geisser correction. Mixed model: Wald F of the method in the "
                         "linear mixed model of the episode means (random intercepts per participant "
                         "and episode).")]
    blocks += methods_blocks(padjust) + _design_blocks(session, methods, folder)
    for task, res in results.items():
        if isinstance(res, str):
            blocks += [Block("heading", display(task)), Block("para", f"Not analysed: {res}")]
        else:
            blocks += _task_blocks(df, res, mixed[task], task, methods, session.dv)
        blocks += answers.answer_blocks(df, trials, task, methods, session.dv)
    blocks += _policy_captions(query_policy_section(df, session, methods, source, padjust)[0])
    return f"{TITLE}: {session.study}", number_blocks(blocks)


def _policy_captions(blocks: list[Block]) -> list[Block]:
    """Captions for the query-policy tables, by what each table holds and the heading above it."""
    heading = ""
    for b in blocks:
        if b.kind == "heading":
            heading = b.text
        elif b.kind == "table" and not b.caption:
            kind = {tuple(apa.DESCRIPTIVE_HEADERS): "descriptives per policy condition",
                    tuple(apa.POSTHOC_HEADERS): "post-hoc paired t-tests between policy conditions"}
            what = kind.get(tuple(b.headers or []))
            if what is None and (b.headers or [])[:2] == ["Condition", "Human pose"]:
                what = "mean per-episode measures by policy condition and human pose"
            b.caption = f"{heading}: {what}" if what else heading
    return blocks


def write_report(folder: str | Path, out: str | Path | None = None,
                 padjust: str = "bonf") -> tuple[Path, Path]:
    """Write report.md (+ figures/) and report.html for a recordings folder."""
    folder = Path(folder)
    if not folder.is_dir():
        raise UserError(f"{folder} is not a folder; pass the recordings folder of a session.")
    out_dir = Path(out) if out else folder
    check_output_dir(out_dir, "--out")
    title, blocks = build_blocks(folder, padjust)
    _check_targets(out_dir, [n for b in blocks if b.kind == "image" and b.png is not None
                             for n in (b.name, svg_name(b.name))])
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
    """Refuse to overwrite a report.md, report.html or figure that no earlier report wrote (a
    figure is ours beside our report.md, or when its own metadata names the report)."""
    md, page = out_dir / "report.md", out_dir / "report.html"
    targets = [(md, _ours(md, f"# {TITLE}")), (page, _ours(page, f"<title>{TITLE}"))]
    md_ours = md.is_file() and targets[0][1]
    targets += [(out_dir / "figures" / name, md_ours or _ours(out_dir / "figures" / name, MARKER))
                for name in figures]
    for path, ours in targets:
        if path.is_dir() or (path.exists() and not ours):
            raise UserError(f"{path} exists and was not written by `leapt-study report`; nothing was "
                            "changed; move it away or pass another --out folder.")
