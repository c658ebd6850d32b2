"""The report's mixed-model part: per task the linear mixed model on episode-level data
(`study.analysis.mixed`), its fixed effects, random-effect variances and pairwise contrasts, and
the RM-ANOVA post-hocs, their Bayes factors and the mixed model's contrasts side by side, with
one sentence on where the two analyses agree.
"""

from __future__ import annotations

import math

import pandas as pd

from study.analysis import apa, cost
from study.analysis.mixed import MixedFit, fit_mixed
from study.analysis.report_render import Block
from study.analysis.rm_results import RMAnalysis
from study.errors import UserError
from study.names import display


def episode_cells(df: pd.DataFrame, task: str, dv: str, methods: list[str]) -> pd.DataFrame:
    """The DV per participant x method x episode: the mean over the episode's steps."""
    sub = df[(df["task"] == task) & (df["measure"] == dv) & df["method"].isin(methods)]
    return sub.groupby(["participant", "method", "episode"], sort=False)["value"].mean().reset_index()


def fit_task(df: pd.DataFrame, task: str, methods: list[str], dv: str,
             padjust: str = "bonf") -> MixedFit | str:
    """The mixed model of one task, or the reason it could not be fitted (a sentence)."""
    cells = episode_cells(df, task, dv, methods)
    episodes = int(cells.groupby("participant")["episode"].nunique().max()) if len(cells) else 0
    cost.announce(f"{display(task)}: mixed model on {len(cells):,} episode-level observations",
                  cost.mixed_seconds(len(cells)))
    try:
        return fit_mixed(cells, "value", "method", "participant",
                         "episode" if episodes > 1 else None, methods, padjust)
    except (UserError, ValueError, ArithmeticError, IndexError) as err:
        return f"the mixed model could not be fitted ({err})"


def omnibus_line(fit: MixedFit) -> str:
    """'F(3, 15) = 20.12, p < .001' (the Wald F of the method effects)."""
    return f"F({apa.df_value(fit.df1)}, {apa.df_value(fit.df2)}) = {apa.num(fit.F)}, {apa.p_value(fit.p)}"


def _model_text(fit: MixedFit, task: str, dv: str) -> str:
    """The model in words and as a formula."""
    ep = (f", a random intercept per episode within the participant ({fit.n_episodes} episodes)"
          if fit.n_episodes is not None else " (one episode per participant and method, so no "
          "episode component)")
    formula = "value ~ method + (1 | participant)" + (" + (1 | participant:episode)"
                                                     if fit.n_episodes is not None else "")
    return (f"{display(task)}: linear mixed model of {display(dv)} on the {fit.n_obs} episode means "
            f"(mean over each episode's steps) of {fit.n_subjects} participants, `{formula}`: "
            f"treatment coding with {display(fit.conditions[0])} as the reference, a random intercept "
            f"per participant{ep}, fitted by REML (statsmodels MixedLM; lme4's lmer gives the same "
            f"figures, tools/r_goldens.py). Omnibus Wald test of the method: {omnibus_line(fit)}.")


def _fixed_rows(fit: MixedFit) -> list[list[str]]:
    ref = display(fit.conditions[0])
    rows = []
    for fe in fit.fixed:
        term = f"Intercept ({ref})" if fe.term == "(Intercept)" else f"{display(fe.term)} – {ref}"
        rows.append([term, apa.num(fe.estimate, 3), apa.num(fe.se, 3),
                     f"[{apa.num(fe.ci95_low, 3)}, {apa.num(fe.ci95_high, 3)}]", apa.num(fe.t),
                     apa.df_value(fe.df), apa.p_cell(fe.p)])
    return rows


def _random_rows(fit: MixedFit) -> list[list[str]]:
    parts = [("Participant (intercept)", fit.var_subject)]
    if fit.var_episode is not None:
        parts.append(("Episode within participant (intercept)", fit.var_episode))
    parts.append(("Residual", fit.var_residual))
    return [[name, apa.num(v, 4), apa.num(math.sqrt(max(v, 0.0)), 4)] for name, v in parts]


def _pairs(names: list[tuple[str, str]]) -> str:
    """'A – B, C – D and E – F'."""
    shown = [f"{display(a)} – {display(b)}" for a, b in names]
    return ", ".join(shown[:-1]) + " and " + shown[-1] if len(shown) > 1 else "".join(shown) or "none"


def agreement(res: RMAnalysis, fit: MixedFit) -> str:
    """One sentence: do the RM-ANOVA and the mixed model find the same omnibus result and the
    same significant pairs?"""
    rm = [(c.a, c.b) for c in res.posthoc if c.significant]
    mm = [(c.a, c.b) for c in fit.contrasts if c.significant]
    omni = (res.reported_p < res.alpha, fit.p < fit.alpha)
    omni_text = ("both omnibus tests are significant" if all(omni) else "neither omnibus test is significant"
                 if not any(omni) else f"only the {'RM-ANOVA' if omni[0] else 'mixed model'}'s omnibus test "
                 "is significant")
    if rm == mm:
        verb = "agree" if omni[0] == omni[1] else "differ only in the omnibus test"
        same = (f"they find the same {len(rm)} significant pair(s) ({_pairs(rm)})" if rm
                else "neither finds a significant pair")
        return f"The RM-ANOVA and the mixed model {verb}: {omni_text}, and {same}."
    both = [p for p in rm if p in mm]
    parts = [f"both find {_pairs(both)}" if both else "they share no significant pair"]
    parts += [f"only the {who} finds {_pairs(only)}" for who, only in (
        ("RM-ANOVA", [p for p in rm if p not in mm]), ("mixed model", [p for p in mm if p not in rm])) if only]
    return (f"The RM-ANOVA and the mixed model differ: {omni_text}; {'; '.join(parts)} significant (each "
            f"paired t-test has {res.prepared.n - 1} df of its own, the mixed model's contrasts share "
            f"{apa.df_value(fit.df2)} df and the episode-level variance).")


def methods_blocks(padjust: str) -> list[Block]:
    """How the three analyses are run and how a Bayes factor reads (defined once, here)."""
    adjust = apa.PADJUST_NAMES.get(padjust, padjust)
    return [Block("heading", "Statistical methods"),
            Block("para", "Per task, three analyses of the method effect: (1) a one-way repeated-measures "
                  "ANOVA on the participant means, Greenhouse–Geisser corrected where Mauchly's test "
                  f"rejects sphericity or cannot be run, with paired t-test post-hocs ({adjust}-adjusted); "
                  "(2) a linear mixed model on the episode means with random intercepts per participant "
                  "and per episode (REML), with Wald tests and the same adjustment for its pairwise "
                  f"contrasts; (3) a Bayes factor for each paired post-hoc. {apa.bayes_note()}.")]


def side_by_side_rows(res: RMAnalysis, fit: MixedFit) -> list[list[str]]:
    """Per pair: the paired t-test's adjusted p, its BF10 and reading, the mixed contrast's p."""
    rows = []
    for c, m in zip(res.posthoc, fit.contrasts, strict=True):
        rows.append([f"{display(c.a)} – {display(c.b)}", apa.num(c.mean_diff, 3),
                     apa.p_cell(c.p_adj) + (" " + apa.stars(c.p_adj) if c.significant else ""),
                     apa.bayes_factor(c.bf10, c.log10_bf10), apa.evidence(c.log10_bf10),
                     f"{apa.num(m.estimate, 3)} [{apa.num(m.ci95_low, 3)}, {apa.num(m.ci95_high, 3)}]",
                     apa.p_cell(m.p_adj) + (" " + apa.stars(m.p_adj) if m.significant else "")])
    return rows


def mixed_blocks(res: RMAnalysis, fit: MixedFit | str, task: str, dv: str) -> list[Block]:
    """The mixed-model part of one task's section."""
    title = display(task)
    if isinstance(fit, str):
        return [Block("heading", "Mixed-effects model", level=3), Block("para", f"Not fitted: {fit}.")]
    adjust = apa.PADJUST_NAMES.get(fit.padjust, fit.padjust)
    k = len(fit.conditions)
    return [
        Block("heading", "Mixed-effects model", level=3),
        Block("para", _model_text(fit, task, dv)),
        *(Block("para", f"Note: {n}.") for n in fit.notes),
        Block("table", headers=["Term", "Estimate", "SE", "95% CI", "t", "df", "p"], rows=_fixed_rows(fit),
              caption=f"{title}: fixed effects of the mixed model of {display(dv)}",
              note="Estimates in the units of the measure; Wald t tests and 95% t intervals with "
                   "between-within df (observations − episodes − (k − 1) for the method effects, "
                   "participants − 1 for the intercept)."),
        Block("table", headers=["Random effect", "Variance", "SD"], rows=_random_rows(fit),
              caption=f"{title}: variance components of the mixed model (REML)",
              note="A variance of 0 lies on the boundary: the model without that term fits as well "
                   "(lme4 calls such a fit singular)."),
        Block("heading", "The analyses side by side", level=3),
        Block("table", headers=["Comparison", "M diff", "Paired t p (adj.)", "BF10", "Evidence",
                                "Mixed estimate [95% CI]", "Mixed p (adj.)"],
              rows=side_by_side_rows(res, fit),
              caption=f"{title}: each pair of methods by the RM-ANOVA post-hoc, its Bayes factor and "
                      "the mixed model's contrast",
              note=f"M diff: the paired t-test's mean difference (first method minus the second) of the "
                   f"participant means; mixed estimate: the mixed model's contrast of the episode means, "
                   f"with its Wald t interval (between-within df = {apa.df_value(fit.df2)}); both p "
                   f"{adjust}-adjusted over the {k * (k - 1) // 2} pairs. BF10 and its reading as under "
                   f"Statistical methods. {apa.star_note('adjusted p')}."),
        Block("para", agreement(res, fit)),
    ]
