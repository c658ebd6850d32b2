"""JZS Bayes factors of the paired post-hocs (Rouder, Speckman, Sun, Morey & Iverson 2009, eq. 1):
a Cauchy prior of scale r = 0.707 on the standardised effect, as pingouin's `bayesfactor_ttest`
and the BayesFactor R package's "medium" prior.

    BF10 = integral_0^inf (1 + n g r^2)^(-1/2) (1 + t^2 / ((1 + n g r^2) df))^(-(df + 1) / 2)
             (2 pi)^(-1/2) g^(-3/2) exp(-1 / (2 g)) dg  /  (1 + t^2 / df)^(-(df + 1) / 2)

with n the number of pairs and df = n - 1: pingouin's formula. pingouin integrates over g with
`scipy.integrate.quad`, one t at a time; here the integral runs over log g, scaled by its peak and
centred on it, by the trapezoid rule in sinh-spaced points, for every pair of a table at once
(44,850 pairs in about 2 s), to 1e-11 in log BF10 (tests/test_bayes.py: against pingouin and
against the integral over the effect size of the noncentral t likelihood). log BF10 stays finite
where BF10 overflows a double (large t and n): `bf10` is then None, `log10_bf10` still holds it.
"""

from __future__ import annotations

import math

import numpy as np

R_MEDIUM = 0.707  #: the prior scale ("medium"), pingouin's and JASP's default
STEP = 1.0 / 32  # of the trapezoid rule in u (x = x0 + s sinh u): 1e-11 in log BF10 or better
CHUNK = 2048  # t statistics integrated at once


def _h(x: np.ndarray, t: np.ndarray, n: int, r: float) -> np.ndarray:
    """log of the integrand times g, over x = log g (g = e^x is the Jacobian)."""
    df = n - 1
    a = 1.0 + n * r * r * np.exp(x)
    return (-0.5 * np.log(a) - (df + 1) / 2 * np.log1p(t * t / (a * df))
            - 0.5 * math.log(2 * math.pi) - 0.5 * x - 0.5 * np.exp(-x))


def _dh(x: np.ndarray, t: np.ndarray, n: int, r: float) -> np.ndarray:
    """d/dx of `_h`: positive left of the peak, negative right of it."""
    df = n - 1
    a = 1.0 + n * r * r * np.exp(x)
    w, q = 1.0 - 1.0 / a, t * t / (a * df)
    return -0.5 * w + (df + 1) / 2 * q * w / (1.0 + q) - 0.5 + 0.5 * np.exp(-x)


def _log_bf10(t: np.ndarray, n: int, r: float) -> np.ndarray:
    """log BF10 of a column of t statistics: the peak x0 of the integrand by bisection, its
    width s from the curvature there, then the trapezoid rule in u with x = x0 + s sinh(u)
    (dense at the peak, reaching x0 - 50 and x0 + 100, where the integrand is below e^-40)."""
    lo, hi = np.full(t.shape, -40.0), np.full(t.shape, 60.0)
    for _ in range(64):
        mid = (lo + hi) / 2
        up = _dh(mid, t, n, r) > 0
        lo, hi = np.where(up, mid, lo), np.where(up, hi, mid)
    x0 = (lo + hi) / 2
    curv = -(_dh(x0 + 1e-4, t, n, r) - _dh(x0 - 1e-4, t, n, r)) / 2e-4
    s = np.minimum(1.0, 1.0 / np.sqrt(np.maximum(curv, 1e-12)))
    u_lo, u_hi = -np.arcsinh(50.0 / s), np.arcsinh(100.0 / s)
    u = u_lo + STEP * np.arange(int(np.ceil(float(np.max(u_hi - u_lo)) / STEP)) + 1)[None, :]
    top = _h(x0, t, n, r)
    f = np.exp(_h(x0 + s * np.sinh(u), t, n, r) - top) * s * np.cosh(u)
    integral = STEP * np.sum(np.where(u <= u_hi, f, 0.0), axis=1, keepdims=True)
    df = n - 1
    return (top + np.log(integral) + (df + 1) / 2 * np.log1p(t * t / df))[:, 0]


def log10_bf10(t: np.ndarray | list[float], n: int, r: float = R_MEDIUM) -> np.ndarray:
    """log10 of the JZS BF10 of each one-sample / paired t statistic, with n pairs each."""
    t = np.asarray(t, float).ravel()
    if n < 2 or not np.isfinite(t).all():
        raise ValueError(f"a Bayes factor needs n >= 2 pairs and finite t statistics (n = {n})")
    out = [_log_bf10(t[i:i + CHUNK, None], n, r) for i in range(0, t.size, CHUNK)]
    return np.concatenate(out or [np.zeros(0)]) / math.log(10.0)


def bf10(t: float, n: int, r: float = R_MEDIUM) -> tuple[float | None, float]:
    """(BF10, log10 BF10) of one t statistic; BF10 is None where it exceeds double precision."""
    lg = float(log10_bf10([t], n, r)[0])
    return (10.0**lg if lg < 300.0 else None), lg
