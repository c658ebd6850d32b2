"""The linear mixed model beside the RM-ANOVA: statsmodels `MixedLM` on episode-level data.

    value ~ condition + (1 | subject) [+ (1 | subject:episode)]

fitted by REML (statsmodels' default, as lme4's `lmer`), treatment coding with the first
condition as the reference, a random intercept per subject and, where the design has several
episodes per subject, a variance component per episode within the subject (every condition is
measured in every episode). `tools/r_goldens.py` fits the same model with lme4 on the fixtures
in tests/fixtures/; tests/test_mixed.py holds the two equal.

Inference: Wald tests with between-within degrees of freedom (as SAS's DDFM=BETWITHIN): a
condition effect or contrast, estimated within the episodes, has df = observations - episodes -
(k - 1); the intercept has df = subjects - 1. (statsmodels itself prints z tests, which with a
handful of subjects are far too liberal.) Pairwise contrasts a - b are adjusted by the same
Bonferroni / Holm method as the RM-ANOVA post-hocs; the omnibus test is the Wald F of the k - 1
condition effects.

A variance component whose REML estimate is 0 (the boundary: lme4 calls such a fit singular)
is fitted as what it is, the model without that term, which has the same likelihood; it is
reported as 0.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass, field
from itertools import combinations
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats as sps
from statsmodels.regression.mixed_linear_model import MixedLM, MixedLMParams, VCSpec

from study.analysis import mixed_reml
from study.analysis.posthoc import adjust_p
from study.errors import UserError

BOUNDARY = 1e-6  # a variance component below this share of the residual variance counts as 0


@dataclass
class FixedEffect:
    """One fixed effect: the reference mean (intercept) or a condition minus the reference."""

    term: str
    estimate: float
    se: float
    ci95_low: float
    ci95_high: float
    t: float
    df: float
    p: float


@dataclass
class Contrast:
    """One pairwise contrast a - b of the condition means."""

    a: str
    b: str
    estimate: float
    se: float
    ci95_low: float
    ci95_high: float
    t: float
    df: float
    p_unc: float
    p_adj: float
    significant: bool


@dataclass
class MixedFit:
    """The fitted model: fixed effects, contrasts, the variance components and the omnibus test."""

    conditions: list[str]
    n_obs: int
    n_subjects: int
    n_episodes: int | None  # subject x episode units; None: one observation per subject x condition
    fixed: list[FixedEffect]
    contrasts: list[Contrast]
    var_subject: float
    var_episode: float | None  # None where the design has no episodes
    var_residual: float
    F: float
    df1: float
    df2: float
    p: float
    reml_criterion: float  # -2 x the REML log-likelihood (lme4's REMLcrit)
    converged: bool
    padjust: str
    alpha: float
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """Every figure under stable keys (docs/STATS.md)."""
        return asdict(self)


@dataclass
class _Design:
    """The model's arrays: outcome, fixed-effects matrix, subject and episode codes."""

    y: np.ndarray
    X: np.ndarray
    subject: np.ndarray
    unit: np.ndarray | None  # subject x episode code per row; None without episodes
    conditions: list[str]


def _design(cells: pd.DataFrame, dv: str, within: str, subject: str, episode: str | None,
            order: list[str] | None) -> _Design:
    """Treatment-coded X (intercept, then one dummy per condition after the first)."""
    conds = [str(c) for c in (order or dict.fromkeys(cells[within].astype(str)))]
    code = cells[within].astype(str).map({c: i for i, c in enumerate(conds)})
    if code.isna().any():
        raise UserError(f"column '{within}' holds a level outside {', '.join(conds)}; fix the order.")
    y = pd.to_numeric(cells[dv], errors="coerce").to_numpy(float)
    if not np.isfinite(y).all():
        raise UserError(f"column '{dv}' holds a missing or non-finite value; the mixed model needs "
                        "a number in every row.")
    c = code.to_numpy(int)
    X = np.zeros((len(c), len(conds)))
    X[:, 0] = 1.0
    rows = np.flatnonzero(c > 0)
    X[rows, c[rows]] = 1.0
    subj = pd.factorize(cells[subject].astype(str), sort=True)[0]
    unit = None
    if episode is not None:
        unit = pd.factorize(cells[subject].astype(str) + "\x00" + cells[episode].astype(str))[0]
    return _Design(y, X, subj, unit, conds)


@dataclass
class _Fit:
    """One REML fit of the model or of a boundary version of it (a variance held at 0)."""

    beta: np.ndarray
    cov: np.ndarray  # covariance of the fixed effects
    var_subject: float
    var_episode: float
    var_residual: float
    llf: float  # REML log-likelihood (lme4's REMLcrit is -2 x this)
    converged: bool


def _vc_spec(d: _Design) -> VCSpec:
    """One indicator column per episode of each subject (statsmodels' groups are sorted)."""
    mats, cols = [], []
    for g in range(int(d.subject.max()) + 1):
        units = d.unit[d.subject == g]
        levels = np.unique(units)
        mats.append((units[:, None] == levels[None, :]).astype(float))
        cols.append([f"episode {u}" for u in levels])
    return VCSpec(["episode"], [cols], [mats])


_TOL = {"bfgs": {"gtol": 1e-10}, "lbfgs": {"pgtol": 1e-10}}  # scaled by statsmodels per observation


def _mixedlm(d: _Design, groups: np.ndarray, vc: VCSpec | None, start: tuple[float, float]) -> Any:
    """statsmodels MixedLM with a random intercept per `groups` (and the variance component
    `vc`), REML, from `start` (the relative variances); None where no optimiser converges."""
    model = MixedLM(d.y, d.X, groups, exog_re=np.ones((len(d.y), 1)), exog_vc=vc)
    params = MixedLMParams.from_components(
        fe_params=np.zeros(d.X.shape[1]), cov_re=np.full((1, 1), start[0]),
        vcomp=np.full(0 if vc is None else 1, start[1]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # judged here: convergence; the boundary was decided before
        for method in ("bfgs", "lbfgs"):
            try:
                res = model.fit(reml=True, start_params=params, method=[method], **_TOL[method])
            except (np.linalg.LinAlgError, ValueError):
                continue
            if res.converged:
                return res
    return None


def _ols(d: _Design) -> _Fit:
    """Both variances at 0: least squares, whose REML variance is SSE / (n - p)."""
    n, p = d.X.shape
    beta, *_ = np.linalg.lstsq(d.X, d.y, rcond=None)
    r = d.y - d.X @ beta
    s2 = float(r @ r) / (n - p)
    logdet = float(np.linalg.slogdet(d.X.T @ d.X)[1])
    crit = (n - p) * (math.log(2 * math.pi) + math.log(s2) + 1.0) + logdet
    return _Fit(beta, s2 * np.linalg.inv(d.X.T @ d.X), 0.0, 0.0, s2, -crit / 2, True)


def _candidate(d: _Design, subject: bool, episode: bool, start: tuple[float, float]) -> _Fit | None:
    """The model with the subject and/or the episode variance free (the others held at 0), from
    the relative variances `start` (subject, episode)."""
    if not subject and not episode:
        return _ols(d)
    groups = d.subject if subject else d.unit
    both = subject and episode
    res = _mixedlm(d, groups, _vc_spec(d) if both else None,
                   start if subject else (start[1], 0.0))
    if res is None:
        return None
    re = float(np.asarray(res.cov_re)[0, 0])
    vs, ve = (re, float(np.asarray(res.vcomp)[0]) if both else 0.0) if subject else (0.0, re)
    vr = float(res.scale)
    return _Fit(np.asarray(res.fe_params, float), _gls_cov(d, vs, ve, vr), vs, ve, vr,
                float(res.llf), True)


def _gls_cov(d: _Design, var_subject: float, var_episode: float, var_residual: float) -> np.ndarray:
    """(X' V^-1 X)^-1 at the REML variances, as lme4's `vcov` (statsmodels' `cov_params` inverts
    the joint Hessian of fixed effects and variances, which differs where the data are
    unbalanced)."""
    info = np.zeros((d.X.shape[1], d.X.shape[1]))
    for g in range(int(d.subject.max()) + 1):
        rows = np.flatnonzero(d.subject == g)
        v = np.full((rows.size, rows.size), var_subject) + var_residual * np.eye(rows.size)
        if d.unit is not None:
            u = d.unit[rows]
            v += var_episode * (u[:, None] == u[None, :])
        x = d.X[rows]
        info += x.T @ np.linalg.solve(v, x)
    return np.linalg.inv(info)


def _fit_best(d: _Design) -> tuple[_Fit, list[str]]:
    """The REML fit. The closed-form profile likelihood (`study.analysis.mixed_reml`, bounded
    at 0) decides which variances are positive and gives the starting values; statsmodels
    MixedLM then fits that model (a variance at 0 is the model without its term, what lme4
    reports as a singular fit). Where MixedLM does not converge, the closed form is reported."""
    episode = d.unit is not None
    vs, ve, vr, crit = mixed_reml.fit(mixed_reml.sums(d.X, d.y, d.subject, d.unit), episode)
    tiny = BOUNDARY * vr
    vs, ve = (vs if vs > tiny else 0.0), (ve if ve > tiny else 0.0)
    fit = _candidate(d, vs > 0, ve > 0, (vs / vr, ve / vr))
    if fit is not None:
        return fit, []
    _, beta, _ = mixed_reml.criterion(mixed_reml.sums(d.X, d.y, d.subject, d.unit), vs / vr, ve / vr)
    return (_Fit(beta, _gls_cov(d, vs, ve, vr), vs, ve, vr, -crit / 2, False),
            ["statsmodels MixedLM did not converge; the closed-form REML estimates are shown"])


def _wald(est: float, se: float, df: float) -> tuple[float, float, float, float]:
    """t, two-sided p and the 95% CI of one estimate."""
    t = est / se if se > 0 else math.copysign(math.inf, est) if est else 0.0
    half = float(sps.t.ppf(0.975, df)) * se
    return t, float(2 * sps.t.sf(abs(t), df)), est - half, est + half


def _contrasts(conds: list[str], beta: np.ndarray, cov: np.ndarray, df: float, padjust: str,
               alpha: float) -> list[Contrast]:
    """Every pair a - b (condition order) with its adjusted p."""
    rows = []
    for i, j in combinations(range(len(conds)), 2):
        lv = np.zeros(len(conds))
        lv[i] += i > 0
        lv[j] -= j > 0
        est, se = float(lv @ beta), float(math.sqrt(max(lv @ cov @ lv, 0.0)))
        t, p, lo, hi = _wald(est, se, df)
        rows.append((conds[i], conds[j], est, se, lo, hi, t, df, p))
    p_adj = adjust_p([r[8] for r in rows], padjust)
    return [Contrast(*r, p_adj=pa, significant=bool(pa < alpha)) for r, pa in zip(rows, p_adj, strict=True)]


def _omnibus(beta: np.ndarray, cov: np.ndarray, df2: float) -> tuple[float, float, float]:
    """The Wald F of the condition effects (all but the intercept), its df and p."""
    b, c = beta[1:], cov[1:, 1:]
    q = float(b @ np.linalg.solve(c, b))
    df1 = float(len(b))
    F = q / df1
    return F, df1, float(sps.f.sf(F, df1, df2))


def fit_mixed(cells: pd.DataFrame, dv: str, within: str, subject: str, episode: str | None = None,
              order: list[str] | None = None, padjust: str = "bonf", alpha: float = 0.05) -> MixedFit:
    """Fit the mixed model to a tidy table (one row per subject x condition [x episode])."""
    adjust_p([], padjust)
    d = _design(cells, dv, within, subject, episode, order)
    fit, notes = _fit_best(d)
    k, n_obs = len(d.conditions), len(d.y)
    n_subj = int(d.subject.max()) + 1
    n_units = n_subj if d.unit is None else int(d.unit.max()) + 1
    df_within = float(max(n_obs - n_units - (k - 1), 1))
    fixed = []
    for i, term in enumerate(["(Intercept)", *d.conditions[1:]]):
        df = float(max(n_subj - 1, 1)) if i == 0 else df_within
        se = float(math.sqrt(fit.cov[i, i]))
        t, p, lo, hi = _wald(float(fit.beta[i]), se, df)
        fixed.append(FixedEffect(term, float(fit.beta[i]), se, lo, hi, t, df, p))
    F, df1, p = _omnibus(fit.beta, fit.cov, df_within)
    return MixedFit(conditions=d.conditions, n_obs=n_obs, n_subjects=n_subj,
                    n_episodes=None if d.unit is None else n_units, fixed=fixed,
                    contrasts=_contrasts(d.conditions, fit.beta, fit.cov, df_within, padjust, alpha),
                    var_subject=fit.var_subject, var_episode=None if d.unit is None else fit.var_episode,
                    var_residual=fit.var_residual, F=F, df1=df1, df2=df_within, p=p,
                    reml_criterion=-2.0 * fit.llf, converged=fit.converged, padjust=padjust, alpha=alpha,
                    notes=notes)
