"""The mixed model and the RM-ANOVA against R: tests/fixtures/r_goldens.json holds what lme4's
lmer (REML) and afex's aov_ez give on four fixtures (tools/r_goldens.py wrote it; no R is
needed here). Fixed effects and contrasts to 1e-4, variances to 1e-3."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from study.analysis import mixed_reml
from study.analysis.mixed import _design, fit_mixed
from study.analysis.report_mixed import agreement
from study.analysis.stats import analyze

ROOT = Path(__file__).resolve().parents[1]
GOLDENS = json.loads((ROOT / "tests" / "fixtures" / "r_goldens.json").read_text(encoding="utf-8"))
NAMES = ("obk_long", "bushtucker", "session_balanced", "session_unbalanced")


def dataset(name: str) -> tuple[dict, pd.DataFrame]:
    ds = GOLDENS[name]["dataset"]
    path = ROOT / ds["file"]
    assert hashlib.sha256(path.read_bytes()).hexdigest() == ds["sha256"], f"{path} changed since the goldens"
    return ds, pd.read_csv(path, dtype=str)


def fit(name: str):
    ds, cells = dataset(name)
    return fit_mixed(cells, ds["dv"], ds["within"], ds["subject"], ds.get("episode"), ds["levels"])


def test_the_goldens_name_their_r():
    v = GOLDENS["versions"]
    assert v["R"].startswith("R version 4.") and v["lme4"] and v["afex"]


@pytest.mark.parametrize("name", NAMES)
def test_the_mixed_model_matches_lme4(name):
    got, want = fit(name), GOLDENS[name]["mixed"]
    assert [fe.term for fe in got.fixed] == want["fixed"]["terms"]
    assert [fe.estimate for fe in got.fixed] == pytest.approx(want["fixed"]["estimate"], abs=1e-4)
    assert [fe.se for fe in got.fixed] == pytest.approx(want["fixed"]["se"], abs=1e-4)
    assert got.var_subject == pytest.approx(want["var_subject"], abs=1e-3)
    assert got.var_residual == pytest.approx(want["var_residual"], abs=1e-3)
    if want["var_episode"] is None:
        assert got.var_episode is None
    else:
        assert got.var_episode == pytest.approx(want["var_episode"], abs=1e-3)
    assert [(c.a, c.b) for c in got.contrasts] == [(c["a"], c["b"]) for c in want["contrasts"]]
    assert [c.estimate for c in got.contrasts] == pytest.approx([c["estimate"] for c in want["contrasts"]], abs=1e-4)
    assert [c.se for c in got.contrasts] == pytest.approx([c["se"] for c in want["contrasts"]], abs=1e-4)
    assert got.reml_criterion == pytest.approx(want["reml_criterion"], abs=1e-4)
    assert got.n_obs == want["n_obs"]


@pytest.mark.parametrize("name", NAMES)
def test_the_rm_anova_matches_afex(name):
    ds, cells = dataset(name)
    res = analyze(cells, ds["dv"], ds["within"], ds["subject"], order=ds["levels"], aggregation="mean")
    want = GOLDENS[name]["rm_anova"]
    a, s = res.anova, res.sphericity
    assert (a.df1, a.df2) == (want["df1"], want["df2"])
    assert a.F == pytest.approx(want["F"], rel=1e-9)
    assert a.p == pytest.approx(want["p"], rel=1e-7)
    assert a.ms_error == pytest.approx(want["mse"], rel=1e-9)
    assert a.eta2_generalised == pytest.approx(want["ges"], rel=1e-9)
    assert a.eta2_partial == pytest.approx(want["pes"], rel=1e-9)
    assert s.mauchly_w == pytest.approx(want["mauchly_w"], rel=1e-7)
    assert s.p == pytest.approx(want["mauchly_p"], rel=1e-6)
    assert s.eps_gg == pytest.approx(want["eps_gg"], rel=1e-9)
    assert s.p_gg == pytest.approx(want["p_gg"], rel=1e-7)
    assert s.eps_hf_uncapped == pytest.approx(want["eps_hf_uncapped"], rel=1e-9)
    assert s.p_hf == pytest.approx(want["p_hf"], rel=1e-7)


def test_a_variance_at_the_boundary_is_zero_as_lme4_says():
    """Field's data: the subject variance's REML estimate is 0 (lme4: a singular fit)."""
    assert GOLDENS["bushtucker"]["mixed"]["singular"] and fit("bushtucker").var_subject == 0.0


@pytest.mark.parametrize("name", ["obk_long", "session_unbalanced"])
def test_the_closed_form_likelihood_is_statsmodels(name):
    """study.analysis.mixed_reml (the start values and boundary decision) computes the REML
    criterion that MixedLM maximised, at MixedLM's estimates."""
    ds, cells = dataset(name)
    got = fit(name)
    d = _design(cells, ds["dv"], ds["within"], ds["subject"], ds.get("episode"), ds["levels"])
    s = mixed_reml.sums(d.X, d.y, d.subject, d.unit)
    crit, beta, s2 = mixed_reml.criterion(s, got.var_subject / got.var_residual,
                                          (got.var_episode or 0.0) / got.var_residual)
    assert crit == pytest.approx(got.reml_criterion, abs=1e-8)
    assert beta == pytest.approx([fe.estimate for fe in got.fixed], abs=1e-8)
    assert s2 == pytest.approx(got.var_residual, rel=1e-8)


def test_the_wald_tests_use_between_within_df():
    got = fit("session_unbalanced")  # 63 observations, 17 participant x episode units, k = 4
    assert got.df2 == 63 - 17 - 3 and all(c.df == got.df2 for c in got.contrasts)
    assert got.fixed[0].df == 6 - 1
    z = np.array([c.t for c in got.contrasts])
    assert [c.p_adj for c in got.contrasts] == pytest.approx(
        np.minimum(1, 6 * np.array([c.p_unc for c in got.contrasts])))
    assert np.all(np.abs(z) > 0)


def test_the_agreement_sentence_names_the_pairs():
    ds, cells = dataset("session_balanced")
    res = analyze(cells, ds["dv"], ds["within"], ds["subject"], order=ds["levels"], aggregation="mean")
    got = fit("session_balanced")
    text = agreement(res, got)
    same = [(c.a, c.b) for c in res.posthoc if c.significant] == [(c.a, c.b) for c in got.contrasts if c.significant]
    assert text.startswith("The RM-ANOVA and the mixed model " + ("agree" if same else "differ"))
    assert text.endswith(".") and text.count(". ") == 0
