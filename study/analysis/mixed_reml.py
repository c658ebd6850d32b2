"""The REML profile likelihood of the nested random-intercept model in closed form, for the
starting values and the boundary decision of `study.analysis.mixed` (which then fits the
chosen model with statsmodels MixedLM).

Per subject i, with episodes j of m_ij observations, V_i = s2 (I + te * blockdiag(J_m_ij) +
ts * J), te and ts the episode and subject variances relative to the residual variance s2. With
A = I + te * blockdiag(J): A^-1 = I - te / (1 + te m) J per episode block, and V_i / s2 = A +
ts 1 1' is inverted by Sherman-Morrison, so every quadratic form a' V^-1 b needs only the sums
of a and b per episode: the likelihood costs O(episodes x p^2), whatever the design's balance.
Bounds (te, ts >= 0) make a variance on the boundary an ordinary optimum at 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize, sparse


@dataclass(frozen=True)
class Sums:
    """What the likelihood needs of the data: W = [X, y], its cross-product, its sums per
    episode (unit), the units' sizes and their subjects."""

    wtw: np.ndarray
    unit_sums: np.ndarray  # units x (p + 1)
    unit_size: np.ndarray
    unit_subject: np.ndarray
    members: sparse.csr_matrix  # subjects x units indicator
    n_subjects: int
    n: int
    p: int


def sums(X: np.ndarray, y: np.ndarray, subject: np.ndarray, unit: np.ndarray | None) -> Sums:
    """The sufficient sums; without episodes every observation is its own unit."""
    w = np.column_stack([X, y])
    unit = np.arange(len(y)) if unit is None else unit
    n_units = int(unit.max()) + 1
    us = np.zeros((n_units, w.shape[1]))
    np.add.at(us, unit, w)
    subj = np.zeros(n_units, int)
    subj[unit] = subject
    n_subj = int(subject.max()) + 1
    members = sparse.csr_matrix((np.ones(n_units), (subj, np.arange(n_units))), shape=(n_subj, n_units))
    return Sums(w.T @ w, us, np.bincount(unit, minlength=n_units).astype(float), subj, members,
                n_subj, len(y), X.shape[1])


def criterion(s: Sums, ts: float, te: float) -> tuple[float, np.ndarray, float]:
    """-2 x the REML log-likelihood at the relative variances (ts, te), profiled over the
    residual variance; with the GLS fixed effects and that residual variance."""
    shrink = te / (1.0 + te * s.unit_size)  # per unit
    m = s.wtw - (s.unit_sums * shrink[:, None]).T @ s.unit_sums
    t = s.members @ (s.unit_sums / (1.0 + te * s.unit_size)[:, None])
    c = s.members @ (s.unit_size / (1.0 + te * s.unit_size))
    m -= (t * (ts / (1.0 + ts * c))[:, None]).T @ t
    p = s.p
    xtvx, xtvy = m[:p, :p], m[:p, p]
    beta = np.linalg.solve(xtvx, xtvy)
    rss = float(m[p, p] - xtvy @ beta)
    s2 = max(rss, 1e-300) / (s.n - p)
    logdet_v = float(np.sum(np.log1p(te * s.unit_size)) + np.sum(np.log1p(ts * c)))
    crit = (s.n - p) * (math.log(2 * math.pi) + math.log(s2) + 1.0) + logdet_v + float(
        np.linalg.slogdet(xtvx)[1])
    return crit, beta, s2


def fit(s: Sums, episode: bool) -> tuple[float, float, float, float]:
    """REML estimates (var_subject, var_episode, var_residual) and the criterion, each variance
    bounded below by 0 (var_episode is 0 without episodes)."""

    def f(theta: np.ndarray) -> float:
        return criterion(s, float(theta[0]), float(theta[1]) if episode else 0.0)[0]

    x0 = np.full(2 if episode else 1, 0.5)
    res = optimize.minimize(f, x0, method="L-BFGS-B", bounds=[(0.0, None)] * len(x0),
                            options={"ftol": 1e-15, "gtol": 1e-10, "maxiter": 500})
    best = res.x
    for start in ([0.0] * len(x0), [2.0] * len(x0)):  # a second start guards a flat profile
        alt = optimize.minimize(f, np.asarray(start, float), method="L-BFGS-B",
                                bounds=[(0.0, None)] * len(x0),
                                options={"ftol": 1e-15, "gtol": 1e-10, "maxiter": 500})
        if alt.fun < f(best) - 1e-10:
            best = alt.x
    ts, te = float(best[0]), float(best[1]) if episode else 0.0
    crit, _, s2 = criterion(s, ts, te)
    return ts * s2, te * s2, s2, crit
