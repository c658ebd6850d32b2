"""study.analysis.stats against published textbook values and against pingouin (independent code)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pingouin as pg
import pytest
from scipy import stats as sps
from stats_tables import stats_args
from statsmodels.stats.multitest import multipletests

from study.analysis import apa
from study.analysis.posthoc import adjust_p
from study.analysis.stats import analyze
from study.cli import main

# Field, A. (2009). Discovering Statistics Using SPSS (3rd ed.), ch. 13, Bushtucker.dat:
# retching times of 8 celebrities after eating four animals (same data in Field, Miles &
# Field 2012, Discovering Statistics Using R, §13.4).
BUSHTUCKER = np.array([[8, 7, 1, 6], [9, 5, 2, 5], [6, 2, 3, 8], [5, 3, 1, 9],
                       [8, 4, 5, 8], [7, 5, 6, 7], [10, 2, 7, 2], [12, 6, 8, 1]], float)
ANIMALS = ["stick_insect", "kangaroo_testicle", "fish_eye", "witchetty_grub"]


def long(wide: pd.DataFrame, subject: str = "subject", within: str = "cond",
         dv: str = "y") -> pd.DataFrame:
    """Wide subjects x conditions to tidy long format."""
    return wide.reset_index(names=subject).melt(id_vars=subject, var_name=within, value_name=dv)


def near(value: float, published: float, decimals: int) -> bool:
    """True when `value` rounds to the published figure printed with `decimals` decimals."""
    return abs(value - published) <= 0.5 * 10.0**-decimals + 1e-12


@pytest.fixture(scope="module")
def bush():
    wide = pd.DataFrame(BUSHTUCKER, columns=ANIMALS)
    return analyze(long(wide), "y", "cond", "subject")


def test_field_bushtucker_omnibus(bush):
    # Field (2009) SPSS output: SS_M = 83.125, SS_R = 153.375, F(3, 21) = 3.79, p = .026.
    a = bush.anova
    assert (a.df1, a.df2) == (3, 21)
    assert a.ss_effect == pytest.approx(83.125, abs=1e-9)
    assert a.ss_error == pytest.approx(153.375, abs=1e-9)
    assert near(a.F, 3.79, 2) and near(a.p, 0.026, 3)
    # The sums of squares are exact, so F = (83.125 / 3) / (153.375 / 21) exactly.
    assert a.F == pytest.approx((83.125 / 3) / (153.375 / 21), abs=1e-12)


def test_field_bushtucker_sphericity(bush):
    # Field (2009): Mauchly's W = .136, chi2(5) = 11.41, p = .047; GG eps = .533, HF = .666,
    # lower bound = .333; GG-corrected p = .063, HF-corrected p = .048.
    s = bush.sphericity
    assert s.testable and s.violated and s.df == 5
    assert near(s.mauchly_w, 0.136, 3) and near(s.chi2, 11.41, 2) and near(s.p, 0.047, 3)
    assert near(s.eps_gg, 0.533, 3) and near(s.eps_hf, 0.666, 3) and near(s.eps_lb, 0.333, 3)
    assert near(s.p_gg, 0.063, 3) and near(s.p_hf, 0.048, 3)
    assert bush.correction == "greenhouse-geisser"


def test_field_bushtucker_bonferroni_posthocs(bush):
    # Field, Miles & Field (2012), pairwise.t.test(paired = TRUE, "bonferroni"):
    # stick-kangaroo .012, stick-fish .006, every other pair 1.000.
    published = {("stick_insect", "kangaroo_testicle"): 0.012,
                 ("stick_insect", "fish_eye"): 0.006}
    for c in bush.posthoc:
        assert near(c.p_adj, published.get((c.a, c.b), 1.0), 3), (c.a, c.b)


def test_field_apa_line(bush):
    # The published GG figures: eps .533 gives df 3 x .533 = 1.60 and 21 x .533 = 11.19.
    assert apa.omnibus_line(bush) == (
        "F(1.60, 11.19) = 3.79, p = .063, η²p = .35, ε = .53 (Greenhouse–Geisser)")


def test_pingouin_docs_rm_anova_wide_complete_cases():
    # pingouin 0.7.0 rm_anova docstring, dataset rm_anova_wide (listwise deletion):
    # ddof1 3, ddof2 24, F 5.200652, p_unc 0.006557, ng2 0.346392, eps 0.694329.
    res = analyze(long(pg.read_dataset("rm_anova_wide")), "y", "cond", "subject")
    assert (res.anova.df1, res.anova.df2) == (3, 24)
    assert res.prepared.n == 9 and len(res.prepared.dropped_subjects) == 3
    for got, pub in [(res.anova.F, 5.200652), (res.anova.p, 0.006557),
                     (res.anova.eta2_generalised, 0.346392), (res.sphericity.eps_gg, 0.694329)]:
        assert near(got, pub, 6)


def test_pingouin_docs_rm_anova_aggregated():
    # pingouin 0.7.0 rm_anova docstring, dataset rm_anova, DesireToKill by Disgustingness:
    # SS 27.485 / 209.952, DF 1 / 92, MS 27.485 / 2.282, F 12.043878, p 0.000793,
    # np2 0.116, ng2 0.025784 (several rows per cell averaged).
    df = pg.read_dataset("rm_anova")
    res = analyze(df, "DesireToKill", "Disgustingness", "Subject", aggregation="mean")
    a = res.anova
    assert (a.df1, a.df2) == (1, 92)
    assert near(a.ss_effect, 27.485, 3) and near(a.ss_error, 209.952, 3)
    assert near(a.ms_error, 2.282, 3) and near(a.eta2_partial, 0.116, 3)
    assert near(a.F, 12.043878, 6) and near(a.p, 0.000793, 6)
    assert near(a.eta2_generalised, 0.025784, 6)
    assert res.prepared.aggregation == "mean" and res.prepared.notes


def test_pingouin_docs_sphericity_epsilon():
    # pingouin 0.7.0 sphericity / epsilon docstrings (A, B, C data):
    # W 0.21, chi2 4.677, dof 2, p 0.096; lb 0.50, gg 0.56, hf 0.62.
    wide = pd.DataFrame({"A": [2.2, 3.1, 4.3, 4.1, 7.2], "B": [1.1, 2.5, 4.1, 5.2, 6.4],
                         "C": [8.2, 4.5, 3.4, 6.2, 7.2]})
    s = analyze(long(wide), "y", "cond", "subject").sphericity
    assert near(s.mauchly_w, 0.21, 3) and near(s.chi2, 4.677, 3) and s.df == 2
    assert near(s.p, 0.096, 3) and s.violated is False
    assert near(s.eps_lb, 0.50, 2) and near(s.eps_gg, 0.56, 2) and near(s.eps_hf, 0.62, 2)


def test_pingouin_docs_friedman():
    # pingouin 0.7.0 friedman docstring (white / red / rose ratings of 12 tasters):
    # W 0.083333, ddof1 2, Q 2.0, p_unc 0.367879.
    wide = pd.DataFrame({"white": [10, 8, 7, 9, 7, 4, 5, 6, 5, 10, 4, 7],
                         "red": [7, 5, 8, 6, 5, 7, 9, 6, 4, 6, 7, 3],
                         "rose": [8, 5, 6, 4, 7, 5, 3, 7, 6, 4, 4, 3]})
    f = analyze(long(wide), "y", "cond", "subject").friedman
    assert f.df == 2 and near(f.chi2, 2.0, 6) and near(f.p, 0.367879, 6)
    assert near(f.kendall_w, 0.083333, 6)


def random_wide(seed: int, n: int, k: int) -> pd.DataFrame:
    """Seeded balanced data with a subject effect, a condition effect and unequal variances."""
    rng = np.random.default_rng(seed)
    y = (rng.normal(0, 1, (n, 1)) + np.linspace(0, 0.8, k)
         + rng.normal(0, 1, (n, k)) * np.linspace(0.5, 2.0, k))
    return pd.DataFrame(y, columns=[f"c{i}" for i in range(k)],
                        index=[f"s{i:02d}" for i in range(n)])


@pytest.mark.parametrize("seed,n,k", [(1, 12, 4), (2, 8, 3), (3, 20, 5), (4, 6, 2), (5, 15, 4)])
def test_agrees_with_pingouin_on_random_data(seed, n, k):
    wide = random_wide(seed, n, k)
    data = long(wide)
    res = analyze(data, "y", "cond", "subject", padjust="holm")
    ref = pg.rm_anova(data=data, dv="y", within="cond", subject="subject",
                      correction=True, detailed=True, effsize="np2").iloc[0]
    ng2 = pg.rm_anova(data=data, dv="y", within="cond", subject="subject").iloc[0]["ng2"]
    assert res.anova.F == pytest.approx(ref["F"], abs=1e-6)
    assert res.anova.p == pytest.approx(ref["p_unc"], abs=1e-6)
    assert res.anova.ss_effect == pytest.approx(ref["SS"], abs=1e-6)
    assert res.anova.eta2_partial == pytest.approx(ref["np2"], abs=1e-6)
    assert res.anova.eta2_generalised == pytest.approx(ng2, abs=1e-6)
    wide_df = data.pivot(index="subject", columns="cond", values="y")
    assert res.sphericity.eps_gg == pytest.approx(pg.epsilon(wide_df, correction="gg"), abs=1e-6)
    hf = min(1.0, pg.epsilon(wide_df, correction="hf"))
    assert res.sphericity.eps_hf == pytest.approx(hf, abs=1e-6)
    if k > 2:
        assert res.sphericity.p_gg == pytest.approx(ref["p_GG_corr"], abs=1e-6)
        assert res.sphericity.mauchly_w == pytest.approx(ref["W_spher"], abs=1e-6)
        assert res.sphericity.p == pytest.approx(ref["p_spher"], abs=1e-6)
        sph = pg.sphericity(wide_df)
        assert res.sphericity.chi2 == pytest.approx(sph.chi2, abs=1e-6)
    post = pg.pairwise_tests(data=data, dv="y", within="cond", subject="subject",
                             padjust="holm")
    for c, (_, row) in zip(res.posthoc, post.iterrows(), strict=True):
        assert (c.a, c.b) == (row["A"], row["B"])
        assert c.t == pytest.approx(row["T"], abs=1e-6)
        assert c.p_unc == pytest.approx(row["p_unc"], abs=1e-6)
        if k > 2:
            assert c.p_adj == pytest.approx(row["p_corr"], abs=1e-6)
        ci = sps.ttest_rel(wide[c.a], wide[c.b]).confidence_interval(0.95)
        assert [c.ci95_low, c.ci95_high] == pytest.approx([ci.low, ci.high], abs=1e-6)
        d = wide[c.a] - wide[c.b]
        assert c.cohen_dz == pytest.approx(d.mean() / d.std(ddof=1), abs=1e-9)


# seed 18 at n = 9, k = 4: ties in 5 of the 6 pairs' differences, zeros beside ties in 2 (with
# ties or zeros and n <= 13, scipy's Wilcoxon p is an exact test over all 2**n sign flips: a small
# n keeps that quick)
@pytest.mark.parametrize("seed,n,k", [(18, 9, 4), (12, 9, 3), (13, 10, 2)])
def test_nonparametric_agrees_with_scipy_and_pingouin(seed, n, k):
    wide = random_wide(seed, n, k).round(1)  # rounding produces ties
    data = long(wide)
    res = analyze(data, "y", "cond", "subject")
    ref = pg.friedman(data=data, dv="y", within="cond", subject="subject").iloc[0]
    assert res.friedman.chi2 == pytest.approx(ref["Q"], abs=1e-6)
    assert res.friedman.p == pytest.approx(ref["p_unc"], abs=1e-6)
    assert res.friedman.kendall_w == pytest.approx(ref["W"], abs=1e-6)
    if k > 2:
        sp = sps.friedmanchisquare(*wide.to_numpy().T)
        assert res.friedman.chi2 == pytest.approx(sp.statistic, abs=1e-6)
    p_unc = []
    for c in res.friedman.posthoc:
        w = pg.wilcoxon(wide[c.a], wide[c.b]).iloc[0]
        assert c.W == pytest.approx(w["W_val"], abs=1e-6)
        assert c.p_unc == pytest.approx(w["p_val"], abs=1e-6)
        assert c.rank_biserial == pytest.approx(w["RBC"], abs=1e-6)
        p_unc.append(c.p_unc)
    bonf = multipletests(p_unc, method="bonferroni")[1]
    assert [c.p_adj for c in res.friedman.posthoc] == pytest.approx(list(bonf), abs=1e-12)


@pytest.mark.parametrize("method,sm", [("bonf", "bonferroni"), ("holm", "holm")])
def test_adjust_p_matches_statsmodels(method, sm):
    rng = np.random.default_rng(7)
    for _ in range(20):
        p = list(rng.uniform(0, 0.2, rng.integers(1, 8)))
        assert adjust_p(p, method) == pytest.approx(list(multipletests(p, method=sm)[1]),
                                                    abs=1e-12)


def test_apa_formatting_rules():
    assert apa.p_value(0.0004) == "p < .001"
    assert apa.p_value(0.0431) == "p = .043"
    assert apa.p_value(0.99999) == "p > .999"
    assert apa.bounded(0.2213) == ".22" and apa.bounded(-0.05) == "-.05"
    assert apa.num(966.3213) == "966.32" and apa.df_value(33.0) == "33"
    assert apa.df_value(11.18976) == "11.19"


def test_apa_line_without_correction():
    wide = pd.DataFrame({"A": [2.2, 3.1, 4.3, 4.1, 7.2], "B": [1.1, 2.5, 4.1, 5.2, 6.4],
                         "C": [8.2, 4.5, 3.4, 6.2, 7.2]})
    res = analyze(long(wide), "y", "cond", "subject")
    ref = pg.rm_anova(long(wide), dv="y", within="cond", subject="subject",
                      effsize="np2").iloc[0]
    assert res.correction == "none"
    p = f"{ref['p_unc']:.3f}"[1:]
    eta = f"{ref['np2']:.2f}"[1:]
    assert apa.omnibus_line(res) == f"F(2, 8) = {ref['F']:.2f}, p = {p}, η²p = {eta}"


def test_cli_json_matches_pingouin(tmp_path, capsys):
    wide = random_wide(21, 12, 4)
    data = long(wide, "pid", "method", "kl").sample(frac=1, random_state=0)
    path = tmp_path / "tidy.csv"
    data.to_csv(path, index=False)
    rc = main(["stats", str(path), "--dv", "kl", "--within", "method", "--subject", "pid",
               "--order", "c0,c1,c2,c3", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    ref = pg.rm_anova(data=data, dv="kl", within="method", subject="pid", correction=True,
                      detailed=True).iloc[0]
    assert out["input"]["conditions"] == ["c0", "c1", "c2", "c3"]
    assert out["anova"]["F"] == pytest.approx(ref["F"], abs=1e-6)
    assert out["sphericity"]["mauchly_w"] == pytest.approx(ref["W_spher"], abs=1e-6)
    assert len(out["posthoc"]["comparisons"]) == 6
    assert out["apa"]["omnibus"].startswith("F(")


def test_cli_text_and_out(tmp_path):
    path = tmp_path / "tidy.csv"
    long(pd.DataFrame(BUSHTUCKER, columns=ANIMALS)).to_csv(path, index=False)
    out = tmp_path / "stats.txt"
    rc = main(stats_args(path, "--out", str(out)))
    text = out.read_text(encoding="utf-8")
    assert rc == 0 and "F(1.60, 11.19) = 3.79, p = .063" in text and "Friedman" in text


def test_cli_error_exit_code(tmp_path, capsys):
    path = tmp_path / "tidy.csv"
    long(pd.DataFrame(BUSHTUCKER, columns=ANIMALS)).to_csv(path, index=False)
    rc = main(["stats", str(path), "--dv", "nope", "--within", "cond", "--subject", "subject"])
    err = capsys.readouterr().err
    assert rc == 2 and str(path) in err and "'nope'" in err
