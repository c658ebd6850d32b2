"""`docs/RESULTS_ACTIVE.md`: the query-policy study (`protocols/active.toml`), written from
`results/active/` (the session's `session.json` and `results.csv`, copied from its recordings
folder) with the report's own query-policy analysis (`study.analysis.report_policy`)."""

from __future__ import annotations

from pathlib import Path

from study.analysis.report_load import ROBOT_METHOD, load_results, load_session
from study.analysis.report_policy import policy_means, query_policy_section
from study.analysis.report_render import markdown_lines
from study.manifest import SessionManifest
from study.names import display
from study.pages.text import f2, md_table

FOLDER = Path("results") / "active"


def _design_text(session: SessionManifest) -> str:
    design = session.design or {}
    conds = [c["id"] for c in design.get("conditions", [])]
    kinds = sorted({p.kind for p in session.participants})
    costs = {t: r.get("query_cost") for t, r in session.protocol.get("robot", {}).items()
             if isinstance(r, dict) and "query_cost" in r}
    cost = ", ".join(f"{display(t)} {c} nats" for t, c in costs.items())
    return (f"{len(session.participants)} {'/'.join(kinds)} participants x {len(session.tasks)} tasks "
            f"({', '.join(display(t) for t in session.tasks)}) x {len(conds)} policy conditions "
            f"({', '.join(conds)}) x {session.episodes_per_task} episodes per condition, "
            f"{len(session.methods)} methods live, N = {session.particles}, seed {session.seed}, "
            f"autocast {session.autocast}. The query cost is fixed in the protocol before any result: {cost}.")


def _verdicts(session: SessionManifest, targets: dict[str, list[list[str]]]) -> list[str]:
    """One row per task and target, from the report's own target rows (`query_policy_section`)."""
    body = [[display(task), target, measured, f"**{verdict}**"]
            for task in session.tasks for target, measured, verdict in targets.get(task, [])]
    return md_table(["task", "target", "measured", "verdict"], body)


def _pose_lines(df, session: SessionManifest) -> list[str]:
    """Per task, each condition's useless queries and correct actions per pose, in one sentence."""
    conditions = [c["id"] for c in session.design["conditions"]]
    out = []
    robot = df[df.method == ROBOT_METHOD]
    for task in session.tasks:
        sub = robot[robot.task == task]
        cells = sub.pivot_table(index=["human_pose", "condition"], columns="measure", values="value", aggfunc="mean")
        parts = []
        for pose in sorted(set(sub.human_pose.astype(str))):
            per = [f"{c} {f2(cells.loc[(pose, c), 'useless_queries'])} / {f2(cells.loc[(pose, c), 'correct_action'])}"
                   for c in conditions if (pose, c) in cells.index]
            parts.append(f"at the {pose} pose " + ", ".join(per))
        out.append(f"- {display(task)} (useless queries per episode / share of correct final actions): "
                   + "; ".join(parts) + ".")
    return out


def render(root: Path) -> str:
    """The text of docs/RESULTS_ACTIVE.md from `root`/results/active."""
    folder = Path(root) / FOLDER
    session = load_session(folder)
    df = load_results(folder, session)
    source = (FOLDER / "results.csv").as_posix()
    blocks, targets = query_policy_section(df, session, session.methods, source)
    wide_ok = all(not policy_means(df, t, "useless_queries", [c["id"] for c in session.design["conditions"]]).empty
                  for t in session.tasks)
    lines = ["# Query policies: results (`protocols/active.toml`)", "",
             "<!-- Written by `leapt-study pages` from results/active/; edit the generator (study/pages/), "
             "not this page. History: docs/journal/. -->", "",
             "Does a robot that asks from its own perspective taking ask fewer useless questions? The robot's "
             "query policy is a within-subject factor: the paper's script, information gain from "
             "LEAPT-Transformer's own samples and visual PT, and information gain on the exact posterior "
             "(docs/MODELS.md, \"Query policies\").", "",
             "```bash",
             ".venv/bin/leapt-study run protocols/active.toml --out recordings/active --jobs 2 --models models/pilot",
             "cp recordings/active/session.json recordings/active/results.csv results/active/",
             ".venv/bin/leapt-study pages",
             "```", "",
             _design_text(session), "",
             "## Verdict on the targets", "",
             "The model-driven robot must ask fewer useless queries than the scripted one (significant), be no "
             "worse on correct final actions, and stay within 10 % of the Bayes-driven robot on each measure.", "",
             *_verdicts(session, targets), ""]
    if wide_ok:
        lines += ["Where the conditions differ, by human pose:", "", *_pose_lines(df, session), ""]
    lines += markdown_lines(blocks, "", folder)
    return "\n".join(lines).rstrip("\n") + "\n"

