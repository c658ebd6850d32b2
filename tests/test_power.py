"""Power by simulation: against a design whose power is known in closed form (a paired t-test:
the noncentral t), the vectorised analysis against the report's own, and `leapt-study power`
on a demo study (table, CSV, figure, seeds, refusals)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from demo_results import write_demo_results
from scipy import stats as sps
from stats_tables import tidy
from statsmodels.stats.proportion import proportion_confint

from study.analysis.posthoc import adjust_p
from study.analysis.power import (
    PowerModel,
    adjust,
    omnibus_p,
    pair_p,
    power_curve,
    simulate_means,
    wilson,
)
from study.analysis.stats import analyze
from study.cli import main

# two conditions 0.5 apart; participant means differ by sd sqrt(2 * residual / episodes) = 1
PAIRED = PowerModel(("a", "b"), (0.0, 0.5), var_subject=0.4, var_episode=0.3, var_residual=1.0, episodes=2)


def exact_power(n: int, delta: float, alpha: float = 0.05) -> float:
    """Two-sided paired t-test with n pairs and standardised effect delta."""
    df, nc = n - 1, delta * math.sqrt(n)
    crit = sps.t.ppf(1 - alpha / 2, df)
    return float(sps.nct.sf(crit, df, nc) + sps.nct.cdf(-crit, df, nc))


def test_a_paired_t_test_has_the_noncentral_t_power():
    sims = 4000
    rows = power_curve(PAIRED, [5, 10, 20, 40], sims, seed=3)
    assert {r.test for r in rows} == {"omnibus", "a - b"}
    for r in rows:
        want = exact_power(r.participants, 0.5)
        assert abs(r.power - want) <= 4 * math.sqrt(want * (1 - want) / sims), (r, want)
        assert r.ci95_low <= r.power <= r.ci95_high
    omni = {r.participants: r.hits for r in rows if r.test == "omnibus"}
    pair = {r.participants: r.hits for r in rows if r.test != "omnibus"}
    assert omni == pair  # with two conditions F = t^2


def test_no_effect_gives_alpha():
    model = PowerModel(tuple("abcd"), (1.0,) * 4, 0.5, 0.2, 1.0, 1)
    sims = 4000
    rows = power_curve(model, [8, 20], sims, seed=5)
    for r in rows:
        if r.test == "omnibus":
            assert r.power <= 0.05 + 4 * math.sqrt(0.05 * 0.95 / sims)
        else:  # Bonferroni over 6 pairs
            assert r.power <= 0.05 / 6 + 4 * math.sqrt(0.05 / 6 / sims)


def test_seeded_and_each_size_on_its_own():
    a = power_curve(PAIRED, [6, 12], 200, seed=1)
    b = power_curve(PAIRED, [12], 200, seed=1)
    assert a == power_curve(PAIRED, [6, 12], 200, seed=1)
    assert [r for r in a if r.participants == 12] == b
    assert a != power_curve(PAIRED, [6, 12], 200, seed=2)


@pytest.mark.parametrize("n, k", [(3, 4), (6, 4), (10, 3), (5, 2), (12, 5)])
def test_the_vectorised_analysis_is_the_reports(n, k):
    """Per simulated study: the p the report would print (GG where Mauchly rejects or cannot
    run) and the Holm-adjusted paired t-tests."""
    model = PowerModel(tuple("ABCDE"[:k]), tuple(np.linspace(0, 1, k)), 0.5, 0.2, 1.0, 2)
    y = simulate_means(model, n, 25, np.random.default_rng(n * k))
    y[:, :, 0] *= 3  # unequal variances: sphericity often rejected
    p_omni, p_pairs = omnibus_p(y, 0.05), adjust(pair_p(y), "holm")
    for s in range(len(y)):
        res = analyze(tidy(y[s]), "y", "cond", "subject", padjust="holm")
        assert res.reported_p == pytest.approx(p_omni[s], abs=1e-12)
        assert [c.p_adj for c in res.posthoc] == pytest.approx(p_pairs[s], abs=1e-12)


def test_adjustments_and_wilson_are_the_references():
    p = np.random.default_rng(0).uniform(size=(50, 6)) ** 3
    for method in ("bonf", "holm"):
        assert adjust(p, method) == pytest.approx(np.array([adjust_p(list(r), method) for r in p]))
    for hits, n in ((0, 20), (7, 20), (20, 20), (412, 500)):
        assert wilson(hits, n) == pytest.approx(proportion_confint(hits, n, method="wilson"), abs=1e-12)


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    return write_demo_results(tmp_path_factory.mktemp("power") / "rec", seed=4, n_participants=6,
                              episodes=2, steps=3)


def test_the_command_prints_the_table_and_writes_the_figure(demo, capsys):
    args = ["power", str(demo), "--participants", "4", "8", "--simulations", "60", "--seed", "9"]
    assert main(args) == 0
    out = capsys.readouterr().out
    for text in ("Fetch-Tool: power by simulation (60 studies per size", "omnibus (RM-ANOVA)",
                 "LEAPT-Transformer – LEAPT-GRU", "n = 4", "n = 8", f"wrote {demo / 'power.png'}"):
        assert text in out
    csv_text = (demo / "power.csv").read_text()
    assert csv_text.startswith("task,participants,test,hits,simulations,power,ci95_low,ci95_high\n")
    assert len(csv_text.splitlines()) == 1 + 2 * 2 * 7  # tasks x sizes x (omnibus + 6 pairs)
    assert (demo / "power.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert b"leapt-study power" in (demo / "power.svg").read_bytes()[:4096]
    assert main(args) == 0  # its own files are rewritten, with the same numbers
    assert (demo / "power.csv").read_text() == csv_text


@pytest.mark.parametrize("extra, says", [
    (["--participants", "1", "8"], "--participants must lie between 2"),
    (["--simulations", "5"], "--simulations must lie between 10"),
    (["--alpha", "1.5"], "--alpha must lie strictly between 0 and 1"),
    (["--out", "table.txt"], "must end in .csv"),
])
def test_bad_options_are_one_sentence(demo, capsys, extra, says):
    assert main(["power", str(demo), *extra]) == 2
    err = capsys.readouterr().err
    assert says in err and len(err.strip().splitlines()) == 1


def test_a_file_it_did_not_write_is_kept(demo, tmp_path, capsys):
    mine = tmp_path / "mine.csv"
    mine.write_text("my notes\n")
    assert main(["power", str(demo), "--out", str(mine), "--simulations", "10"]) == 2
    assert "exists" in capsys.readouterr().err and mine.read_text() == "my notes\n"
