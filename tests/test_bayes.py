"""The JZS Bayes factor of the paired post-hocs against pingouin's published value, against
pingouin itself (an independent quadrature) and against the integral over the effect size of the
noncentral t likelihood (a different formula for the same number)."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pingouin as pg
import pytest
from scipy import integrate
from scipy import stats as sps
from stats_tables import scores, tidy

from study.analysis import apa
from study.analysis.bayes import bf10, log10_bf10
from study.analysis.stats import analyze
from study.cli import main

GRID = [(t, n) for n in (2, 3, 5, 10, 30, 100) for t in (0.0, 0.3, -1.0, 2.0, 3.5, -6.0, 12.0)]


def test_pingouin_published_value():
    # pingouin's bayesfactor_ttest documentation: t = 3.5, 20 pairs -> "Bayes Factor: 17.185"
    assert f"{bf10(3.5, 20)[0]:.3f}" == "17.185"


@pytest.mark.parametrize("t, n", GRID)
def test_matches_pingouin(t, n):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # quad's accuracy warnings at the extremes
        ref = pg.bayesfactor_ttest(t, n, paired=True, r=0.707)
    assert bf10(t, n)[0] == pytest.approx(ref, rel=1e-5)


def direct(t: float, n: int, r: float = 0.707) -> float:
    """BF10 as the marginal likelihood of t under delta ~ Cauchy(0, r) over its likelihood at 0."""
    df = n - 1
    f = lambda d: sps.nct.pdf(t, df, d * math.sqrt(n)) * sps.cauchy.pdf(d, scale=r)  # noqa: E731
    peak = t / math.sqrt(n)
    val = sum(integrate.quad(f, a, b, limit=400, epsabs=0, epsrel=1e-11)[0]
              for a, b in ((-np.inf, peak - 5), (peak - 5, peak + 5), (peak + 5, np.inf)))
    return val / sps.t.pdf(t, df)


@pytest.mark.parametrize("t, n", [(0.0, 10), (1.0, 12), (2.5, 8), (-4.0, 30), (8.0, 3), (15.0, 40), (3.0, 2)])
def test_matches_the_integral_over_the_effect_size(t, n):
    assert bf10(t, n)[0] == pytest.approx(direct(t, n), rel=1e-8)


def test_vectorised_and_one_at_a_time_agree_and_huge_t_stays_finite():
    ts = np.array([t for t, _ in GRID[:7]])
    assert log10_bf10(ts, 12) == pytest.approx([bf10(t, 12)[1] for t in ts], abs=1e-12)
    bf, lg = bf10(2000.0, 500)  # far beyond a double
    assert bf is None and 600 < lg < 2000 and apa.bayes_factor(bf, lg).startswith(f"{10 ** (lg % 1):.1f}e+")


@pytest.mark.parametrize("bf, reading", [(150, "extreme for H1"), (31, "very strong for H1"), (12, "strong for H1"),
                                         (3.2, "moderate for H1"), (1.5, "anecdotal for H1"),
                                         (1 / 1.5, "anecdotal for H0"), (1 / 4, "moderate for H0"),
                                         (1 / 20, "strong for H0"), (1 / 50, "very strong for H0"),
                                         (1 / 500, "extreme for H0"), (1.0, "none either way")])
def test_the_reading(bf, reading):
    assert apa.evidence(math.log10(bf)) == reading


def test_every_post_hoc_has_its_bayes_factor_in_the_json(tmp_path, capsys):
    y = scores(n=9, k=3, seed=2)
    res = analyze(tidy(y), "y", "cond", "subject")
    for c in res.posthoc:
        assert c.bf10 == pytest.approx(pg.bayesfactor_ttest(c.t, c.n, paired=True), rel=1e-6)
    tidy(y).to_csv(tmp_path / "t.csv", index=False)
    assert main(["stats", str(tmp_path / "t.csv"), "--dv", "y", "--within", "cond", "--subject", "subject",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [c["bf10"] for c in out["posthoc"]["comparisons"]] == pytest.approx([c.bf10 for c in res.posthoc])
    assert all(math.isfinite(c["log10_bf10"]) for c in out["posthoc"]["comparisons"])
