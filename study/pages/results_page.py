"""`docs/RESULTS.md`: the simulated-human evaluation's current state, written from the
evaluation folders (`study.pages.evaluations`). Every number on the page is inserted here from
the rows; the fixed prose carries none.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from leapt.methods import BASELINES, CONTENDERS
from study.evaluation.episode import LIMIT
from study.evaluation.targets import TargetRow, target_rows, target_text
from study.names import display
from study.pages.evaluations import Evaluation, load_evaluations
from study.pages.text import f3, md_table, range_text

MEASURES = (("robot_belief_kl", "robot belief"), ("visual_pt_kl", "visual PT"), ("belief_pt_kl", "belief PT"))
LATE_STEP = 6  # "late" steps of Table-Assembly's diagnosis: t >= 6, after the table moves
#: the contender whose late-step belief-PT gap per hole Table-Assembly's diagnosis reports (a
#: choice of this page, made on the results; the registry says which methods are contenders)
DIAGNOSED = "leapt_gru"

HEADER = """# Results: simulated-human evaluation (paper §IV)

<!-- Written by `leapt-study pages` from results/evaluate/ and results/evaluate_seeds/; edit the
generator (study/pages/), not this page. History: docs/journal/. -->

The paper's simulated-human experiments on the shipped models: each method's robot belief, visual
perspective-taking (PT) and belief PT, scored by the KL between its decoded samples' labels and
the exact Bayes-rational distribution ([EVALUATION.md](EVALUATION.md) defines the measures).
Test plans walk each task's hidden states in whole blocks, every block in a seeded order
(`Task.test_block`), so every figure weighs every hidden state equally.

## How to reproduce

```bash
.venv/bin/leapt-study evaluate --task all --episodes 24 --particles 100 --seed 0 --figures docs/img --force
.venv/bin/leapt-study evaluate --task T --models models/pilot --world-models checkpoints/seeds/sS \\
    --out results/evaluate_seeds/T_sS --force      # another training seed's four world models
.venv/bin/leapt-study pages                          # rewrites this page and RESULTS_ACTIVE.md
```

Another seed's world models are trained with `leapt-study train --task T --method M --seed S
--out checkpoints/seeds/sS/T --classifiers models/pilot` on the seed-0 dataset; d_chi and the
classifiers stay seed 0's. Training checkpoints are not in the repository.
"""

VERDICT_RULE = """Each figure: its value with a 95 % bootstrap CI over episodes (2,000 draws, episodes resampled
within each hidden state, so every draw is as balanced as the plan), the mean ± sd over the seeds
evaluated, and the CI of that mean (each seed's episodes resampled; the spread between seeds is
the sd). The verdict is **met** or **missed** only where that CI lies wholly on one side of the
target; where it straddles the target the verdict is **undecided**. "Seeds met" counts the seeds
whose own CI is wholly on the target's side. Targets: belief-PT gap (mean belief-PT KL minus the exact
sampler's) at most the task's bound; LEAPT wins (share of the steps with more than one possible
class where the better LEAPT model is below both baselines) at least 0.8; False-Belief per-stream
accuracy at the last step at least 0.95 for LEAPT, below 0.6 for the baselines when switched."""


def _figure_name(key: str) -> str:
    task, kind, *rest = key.split("/")
    if kind == "gap":
        return f"belief-PT gap, {display(rest[0])}"
    if kind == "wins":
        return "LEAPT wins"
    cond, method = rest
    return f"per-stream accuracy, {cond.replace('_', ' ')}, {display(method)}"


def _ci(c: tuple[float, float, float] | None) -> str:
    return "–" if c is None else f"{f3(c[0])} [{f3(c[1])}, {f3(c[2])}]"


def _target_table(task: str, evs: list[Evaluation], rows: list[TargetRow]) -> list[str]:
    head = ["figure", *[e.label for e in evs], "mean ± sd", "95 % CI of the mean", "target", "verdict",
            "seeds met"]
    body = [[_figure_name(r.key), *[_ci(c) for c in r.per_seed],
             f"{f3(r.mean)} ± {f3(r.sd)}" if np.isfinite(r.sd) else f3(r.mean),
             f"[{f3(r.low)}, {f3(r.high)}]", target_text(r.key), f"**{r.verdict}**",
             f"{r.seeds_met} of {sum(c is not None for c in r.per_seed)}"]
            for r in rows if target_text(r.key) != "–"]  # rows: the task's own (render)
    return [f"### {display(task)}", "", *md_table(head, body), ""]


def _runs_table(by_task: dict[str, list[Evaluation]]) -> list[str]:
    body = []
    for task, evs in by_task.items():
        for e in evs:
            models = e.meta.get("world_models") or e.meta.get("checkpoints", "")
            body.append([display(task), e.label, f"`{e.folder.name}`", f"`{models}`", e.plan,
                         str(e.rows.episode.nunique()), str(e.meta.get("particles", ""))])
    return md_table(["task", "run", "folder", "world models", "plan", "episodes", "N"], body)


def _mean_kl(evs: list[Evaluation]) -> pd.DataFrame:
    """Mean KL per measure x method, one column per evaluation."""
    per = [e.rows[e.rows.measure.str.endswith("_kl")].groupby(["measure", "method"]).value.mean() for e in evs]
    return pd.concat(per, axis=1)


def _kl_table(kl: dict[str, pd.DataFrame]) -> list[str]:
    methods = (*CONTENDERS, *BASELINES, LIMIT)
    body = []
    for task, table in kl.items():
        for measure, name in MEASURES:
            cells = []
            for m in methods:
                v = table.loc[(measure, m)].to_numpy(float) if (measure, m) in table.index else np.array([])
                v = v[np.isfinite(v)]
                cells.append("–" if not len(v) else f"{f3(v.mean())} ± {f3(v.std(ddof=1))}" if len(v) > 1 else f3(v[0]))
            body.append([display(task), name, *cells])
    return md_table(["task", "measure", *[display(m) if m != LIMIT else "exact sampler" for m in methods]], body)


def _seed_means(table: pd.DataFrame, measure: str) -> dict[str, float]:
    return {m: float(np.nanmean(table.loc[(measure, m)].to_numpy(float)))
            for m in (*CONTENDERS, *BASELINES, LIMIT) if (measure, m) in table.index}


def _claim(task: str, table: pd.DataFrame, measure: str) -> str:
    means = _seed_means(table, measure)
    leapt = [means[m] for m in CONTENDERS if m in means]
    base = [means[m] for m in BASELINES if m in means]
    if not leapt or not base:
        return f"{display(task)}: not measured"
    verdict = ("reproduced" if max(leapt) < min(base) else
               "partly reproduced" if min(leapt) < min(base) else "not reproduced")
    return (f"{display(task)} **{verdict}**: LEAPT {range_text(leapt)} against "
            + " / ".join(f"{display(m)} {f3(means[m])}" for m in BASELINES if m in means)
            + f" (exact sampler {f3(means.get(LIMIT, float('nan')))})")


def _paper_section(kl: dict[str, pd.DataFrame], rows: list[TargetRow]) -> list[str]:
    out = ["## Does it reproduce the paper? (Section IV-B)", "",
           "Mean KL over steps and episodes, mean over the seeds evaluated; \"reproduced\" where both LEAPT "
           "models are below both baselines, \"partly\" where one is.", ""]
    claims = (("robot_belief_kl", "Robot belief", "LEAPT maintains more accurate beliefs given only ego observations"),
              ("visual_pt_kl", "Visual PT", "what the human sees"),
              ("belief_pt_kl", "Belief PT", "LEAPT better infers the other agent's beliefs"))
    for measure, title, quote in claims:
        parts = "; ".join(_claim(t, table, measure) for t, table in kl.items())
        out += [f"- **{title}** (\"{quote}\"): {parts}."]
    fb = {r.key.split("/", 3)[3]: r for r in rows if r.key.startswith("false_belief/fb/switched/")}
    if fb:
        leapt = [fb[m].mean for m in CONTENDERS if m in fb]
        base = [fb[m].mean for m in BASELINES if m in fb]
        above = bool(leapt and base and min(leapt) > max(base))
        verdict = ("reproduced" if above and max(base) < 0.6 else "partly reproduced" if above or
                   (base and min(base) < 0.6) else "not reproduced")
        out += [f"- **False belief** (\"when the boxes are switched, the baselines fail\"): **{verdict}** (both LEAPT "
                "models above both baselines, and both baselines below the 0.6 bound): per-stream accuracy when "
                "switched, LEAPT "
                f"{range_text(leapt)} against " + " / ".join(f"{display(m)} {f3(fb[m].mean)}" for m in BASELINES if m in fb)
                + " (chance 0.5)."]
    return out + [""]


def _hole_table(ev: Evaluation) -> tuple[list[str], pd.DataFrame]:
    """Table-Assembly's late-step belief-PT KL per hole (seed 0)."""
    bp = ev.rows[(ev.rows.measure == "belief_pt_kl") & (ev.rows.step >= LATE_STEP)]
    tab = bp.groupby(["hidden", "method"]).value.mean().unstack()
    tab = tab.reindex(sorted(tab.index, key=lambda h: int(str(h).split()[-1])))
    cols = [m for m in (*CONTENDERS, *BASELINES, LIMIT) if m in tab.columns]
    body = [[str(h), *[f3(tab.loc[h, m]) for m in cols]] for h in tab.index]
    return md_table(["hole", *[display(m) if m != LIMIT else "exact sampler" for m in cols]], body), tab


def _missed_section(by_task: dict[str, list[Evaluation]], rows: list[TargetRow]) -> list[str]:
    out = ["## What is missed, with its diagnosis", ""]
    open_rows = [r for r in rows if not r.verdict.startswith(("met", "("))]
    if not open_rows:
        return out + ["Every target is met.", ""]
    for r in open_rows:
        task = r.key.split("/")[0]
        out.append(f"- **{display(task)}, {_figure_name(r.key)}: {r.verdict}** (mean {f3(r.mean)}, 95 % CI "
                   f"[{f3(r.low)}, {f3(r.high)}], target {target_text(r.key)}).")
    ta = by_task.get("table_assembly")
    if ta and any(r.key.startswith("table_assembly/") for r in open_rows):
        out += ["", *_table_assembly_diagnosis(ta[0])]
    return out + [""]


def _table_assembly_diagnosis(ev: Evaluation) -> list[str]:
    table, tab = _hole_table(ev)
    lim = tab[LIMIT] if LIMIT in tab.columns else 0.0
    gru = (tab[DIAGNOSED] - lim) if DIAGNOSED in tab.columns else pd.Series(dtype=float)
    worst = gru.sort_values(ascending=False)
    high = worst[worst > 0.5]
    spread = ("the late-step floor sits at a few holes" if len(high) <= len(gru) / 3
              else "the late-step floor is spread over most holes")
    robot = ev.rows[(ev.rows.measure == "robot_belief_kl") & (ev.rows.step >= ev.rows.step.max() - 1)]
    robot_max = robot[robot.method.isin([*CONTENDERS, *BASELINES])].groupby("method").value.mean().max()
    lines = [f"Where Table-Assembly's gap comes from ({ev.label}, belief-PT KL at t ≥ {LATE_STEP}, mean over "
             f"each hole's episodes): {spread}. "
             f"{display(DIAGNOSED)} is more than 0.5 above the exact sampler at {len(high)} of {len(gru)} holes "
             f"({', '.join(f'{h}: {f3(v)}' for h, v in high.items())}) and at most {f3(gru.drop(high.index).max())} "
             f"at the others. The robot's own belief is not the cause: over the last two steps every method's "
             f"robot-belief KL is at most {f3(robot_max)}. The per-hole figures of every measure and method "
             "are in `results/evaluate/summary.md`.", ""]
    return lines + table


def render(root: Path) -> str:
    """The text of docs/RESULTS.md from the evaluations under `root`."""
    by_task, left_out = load_evaluations(root)
    frames_by_task = {t: [e.rows for e in evs] for t, evs in by_task.items()}
    rows = [r for t, frames in frames_by_task.items() for r in target_rows(frames)]
    lines = [HEADER, "## Runs on this page", "", *_runs_table(by_task), ""]
    if left_out:
        lines += ["Left out (their test plans are not balanced): " + ", ".join(f"`{x}`" for x in left_out) + ".", ""]
    lines += ["## Targets", "", VERDICT_RULE, ""]
    for task, evs in by_task.items():
        lines += _target_table(task, evs, [r for r in rows if r.key.startswith(f"{task}/")])
    kl = {t: _mean_kl(evs) for t, evs in by_task.items()}  # once per task: the KL table and the claims read it
    lines += ["## Mean KL over steps and episodes (mean ± sd over the seeds evaluated)", "", *_kl_table(kl), ""]
    lines += _paper_section(kl, rows)
    lines += _missed_section(by_task, rows)
    lines += [FOOTER]
    return "\n".join(lines).rstrip("\n") + "\n"


FOOTER = """## Figures (seed 0)

`leapt-study evaluate --figures docs/img` writes them: the paper's KL figure (rows robot belief /
visual PT / belief PT, columns the tasks, a line per method, mean ± 95 % t-interval over
episodes, dashed: the exact sampler), False-Belief accuracy at the last step, the PCA of the
simulated human's Fetch-Tool belief latents, and the qualitative Fetch-Tool sample sheet.

![KL](img/results_kl.png)
![False-Belief](img/results_false_belief.png)
![PCA](img/results_pca.png)
![samples](img/results_samples.png)

## Caveats

- Seed 0 runs on the shipped bf16 weights, the other seeds on fp32 checkpoints; the evaluation
  itself is fp32.
- The spread over seeds is over the seeds listed under "Runs on this page"; a task with one seed
  has no sd.
- Evaluation episodes never share a reset seed with training episodes
  (`tests/test_collection_coverage.py`); the classifiers (the instrument) are scored on the
  true renders of every test step (`instrument` rows of `summary.md`).
- The query policies' results are in [RESULTS_ACTIVE.md](RESULTS_ACTIVE.md); the history of
  these results (every round's changes, probes and timings) is in [journal/](journal/)."""
