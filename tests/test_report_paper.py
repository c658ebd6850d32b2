"""The report as a paper needs it: vector and 300-dpi figures, numbered and captioned tables and
figures with APA rules and notes, display names in the prose, CIs of a KL that never reach below
0, and a y scale that shows every method's spread."""

from __future__ import annotations

import html
import io
import re
import xml.etree.ElementTree as ET

import numpy as np
import pandas as pd
import pytest
from demo_results import write_demo_results
from matplotlib.collections import PolyCollection
from PIL import Image
from results_env import copy_active_slice
from scipy import stats as sps

from study import names, results
from study.analysis import apa
from study.analysis.bootstrap import bootstrap_ci
from study.analysis.report import (
    analyze_task,
    build_blocks,
    dv_table,
    write_report,
)
from study.analysis.report_figures import box_plot, choose_scale, curve_plot, step_curves
from study.analysis.report_load import load_results, load_session
from study.analysis.report_policy import MEASURE_NAMES, POLICY_MEASURES, query_policy_section
from study.errors import UserError


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = tmp_path_factory.mktemp("paper")
    rec = write_demo_results(root / "rec", seed=3, n_participants=10, episodes=2, steps=6)
    md, page = write_report(rec, root / "out")
    return rec, md.read_text(encoding="utf-8"), page.read_text(encoding="utf-8"), md.parent


# ---- figures --------------------------------------------------------------------------------------
def test_every_figure_is_an_svg_and_a_300_dpi_png(built):
    _, md, page, out = built
    pngs = re.findall(r"!\[[^\]]*\]\((figures/[^)]+\.png)\)", md)
    assert len(pngs) == 4
    for link in pngs:
        with Image.open(out / link) as im:
            assert round(im.info["dpi"][0]) == 300 and round(im.info["dpi"][1]) == 300
            assert im.size[0] >= 1500 and im.size[1] >= 800  # about 6 x 3 inches at 300 dpi
        svg = out / link.replace(".png", ".svg")
        root = ET.fromstring(svg.read_bytes())
        assert root.tag.endswith("svg") and any(True for _ in root.iter("{http://www.w3.org/2000/svg}path"))
        assert f"({link.replace('.png', '.svg')})" in md  # the markdown links the vector version
    # the page embeds the SVGs themselves
    assert page.count("src='data:image/svg+xml;base64,") == 4


def test_figures_are_reproducible(built, tmp_path):
    rec, md, _, out = built
    again = write_report(rec, tmp_path / "again")[0].parent
    for name in ("fetch_tool_box", "table_assembly_kl_steps"):
        for ext in (".svg", ".png"):
            assert (again / "figures" / f"{name}{ext}").read_bytes() == (out / "figures" / f"{name}{ext}").read_bytes()


def test_a_spread_of_ten_times_and_more_is_drawn_on_a_log_axis():
    near, far = np.array([0.08, 0.12, 0.2]), np.array([4.0, 5.0, 6.5])
    assert choose_scale([near, far]) == ("log", 0.0)
    assert choose_scale([near + 1, far]) == ("linear", 0.0)
    kind, threshold = choose_scale([np.array([0.0, 0.1, 0.2]), far])
    assert kind == "symlog" and 0 < threshold <= 0.01  # zeros stay on the axis, below the log part


def test_the_fetch_tool_leapt_boxes_are_readable_next_to_the_baselines(tmp_path):
    """LEAPT near 0.1, the baselines near 5 (as in the pilot): the LEAPT boxes must take a
    visible share of the axis."""
    rec = write_demo_results(tmp_path / "rec", seed=2, n_participants=8, episodes=1, steps=3)
    df = pd.read_csv(rec / "results.csv")
    scale = {"leapt_transformer": 0.5, "leapt_gru": 0.4, "baseline_s": 12.0, "baseline_d": 15.0}
    df["value"] = df["value"] * df["method"].map(scale)
    df.to_csv(rec / "results.csv", index=False)
    res = analyze_task(dv_table(df, "human_belief_kl"), "fetch_tool", list(scale), "x")
    fig, (kind, _) = box_plot(res, "human_belief_kl")
    ax = fig.axes[0]
    assert kind == "log" and ax.get_yscale() == "log"
    lo, hi = np.log10(ax.get_ylim())
    leapt = res.prepared.wide["leapt_gru"].to_numpy()
    share = (np.log10(leapt.max()) - np.log10(leapt.min())) / (hi - lo)
    linear = np.ptp(leapt) / res.prepared.wide.to_numpy().max()  # its share of a linear axis from 0
    assert share > 0.03 and share > 5 * linear


# ---- CIs of a KL -----------------------------------------------------------------------------------
def _skewed(tmp_path):
    """KL values of 3 participants, one far above the others: the t interval reaches below 0."""
    rec = write_demo_results(tmp_path / "rec", seed=4, n_participants=3, episodes=1, steps=4)
    df = pd.read_csv(rec / "results.csv")
    base = df["participant"].map({"P01": 0.01, "P02": 0.03, "P03": 3.0})
    factor = df["method"].map({"leapt_transformer": 1.0, "leapt_gru": 1.3, "baseline_s": 2.0, "baseline_d": 2.9})
    df["value"] = base * factor * (1.0 + 0.2 * df["step"]) * (1.0 + 0.1 * df["episode"])
    df.loc[df["participant"] == "P02", "value"] *= 1.0 + 0.05 * df["step"]  # not proportional across steps
    df.to_csv(rec / "results.csv", index=False)
    return rec, df


def _t_low(v: np.ndarray) -> float:
    return float(v.mean() - sps.t.ppf(0.975, len(v) - 1) * sps.sem(v))


def test_no_interval_or_band_of_a_kl_goes_below_zero(tmp_path):
    rec, df = _skewed(tmp_path)
    per = df[df["measure"] == "human_belief_kl"].groupby(["task", "method", "participant"])["value"].mean()
    assert min(_t_low(g.to_numpy()) for _, g in per.groupby(["task", "method"])) < 0  # the normal-theory CI would
    for task in ("fetch_tool", "table_assembly"):
        for meas in ("human_belief_kl", "robot_belief_kl"):
            cur = step_curves(df, task, meas)
            assert (cur["lo"] >= 0).all() and (cur["lo"] <= cur["mean"]).all() and (cur["mean"] <= cur["hi"]).all()
        fig, _ = curve_plot(df, task, list(names.METHODS))
        for ax in fig.axes:
            assert ax.get_ylim()[0] >= 0
            bands = [c for c in ax.collections if isinstance(c, PolyCollection)]
            assert bands and all(p.vertices[:, 1].min() >= 0 for c in bands for p in c.get_paths())
    md = write_report(rec, tmp_path / "out")[0].read_text(encoding="utf-8")
    kl_tables = [t for t in md.split("**Table ")[1:] if "KL per method" in t.splitlines()[0]]
    assert len(kl_tables) == 2
    cis = [float(x) for t in kl_tables for lo_hi in re.findall(r"\| \[([^\]]+)\] \|", t) for x in lo_hi.split(", ")]
    assert len(cis) == 2 * 4 * 2 and min(cis) >= 0


def test_bootstrap_ci_is_seeded_and_inside_the_data():
    v = np.array([0.01, 0.02, 0.05, 3.0])
    lo, hi = bootstrap_ci(v, "k")
    assert (lo, hi) == bootstrap_ci(v, "k") and (lo, hi) != bootstrap_ci(v, "other key")
    assert v.min() <= lo <= v.mean() <= hi <= v.max() and _t_low(v) < 0
    assert bootstrap_ci([2.0, 2.0], "k") == (2.0, 2.0) and bootstrap_ci([1.5], "k") == (1.5, 1.5)
    big = np.random.default_rng(0).exponential(1.0, 400)  # large n: close to the t interval
    t_lo, t_hi = sps.t.interval(0.95, len(big) - 1, loc=big.mean(), scale=sps.sem(big))
    assert bootstrap_ci(big, "k") == pytest.approx((t_lo, t_hi), abs=0.25 * sps.sem(big))


# ---- numbering, notes, rules, names ---------------------------------------------------------------
def test_tables_and_figures_are_numbered_with_captions(built):
    _, md, page, _ = built
    tables = re.findall(r"^\*\*Table (\d+)\.\*\* \*([^*]+)\*$", md, flags=re.M)
    figures = re.findall(r"^\*\*Figure (\d+)\.\*\* \*([^*]+)\*$", md, flags=re.M)
    assert [int(n) for n, _ in tables] == list(range(1, md.count("\n|---") + 1))
    assert [int(n) for n, _ in figures] == [1, 2, 3, 4]
    assert all(c.strip() for _, c in tables + figures)
    assert len(re.findall(r"<caption><b>Table \d+\.</b><br><i>[^<]+</i></caption>", page)) == len(tables)
    assert re.findall(r"<figcaption><b>Figure (\d+)\.</b>", page) == ["1", "2", "3", "4"]


def test_star_levels_are_defined_where_stars_appear(built):
    _, md, page, _ = built
    chunks = re.split(r"^\*\*(?:Table|Figure) \d+\.\*\*", md, flags=re.M)[1:]
    starred = [c for c in chunks if re.search(r" \*{1,3} \|", c) or "Brackets join" in c]
    assert len(starred) >= 4  # seed 3 has significant pairs in both tasks: tables and figures
    for c in starred:
        assert apa.star_note("adjusted p") in c
    assert apa.star_note("adjusted p") == "* adjusted p < .05, ** adjusted p < .01, *** adjusted p < .001"
    assert html.escape(apa.star_note("adjusted p")) in page


def test_html_tables_have_apa_rules(built):
    page = built[2]
    css = page.split("<style>")[1].split("</style>")[0].replace("\n", "")
    assert "border-top:2px solid #000" in css and "border-bottom:2px solid #000" in css
    assert "thead th{border-bottom:1px solid #000" in css and "th,td{border:none" in css
    assert "border-left" not in css and "border-right" not in css and "border:1px" not in css


def _prose(md: str) -> str:
    """The markdown's text without code spans and link targets."""
    return re.sub(r"\]\([^)]*\)", "]", re.sub(r"`[^`]*`", "", md))


def _page_text(page: str) -> str:
    page = re.sub(r"<style>.*?</style>|<code>.*?</code>", "", page, flags=re.S)
    return html.unescape(re.sub(r"<[^>]+>", " ", page))


def test_no_snake_case_names_in_the_prose(built):
    _, md, page, _ = built
    snake = [*names.METHODS, *results.MEASURE_NAMES, *(m for m, _ in POLICY_MEASURES), "final_robot_belief_kl",
             "fetch_tool", "table_assembly", "bonf-adjusted"]
    for text in (_prose(md), _page_text(page)):
        found = [s for s in snake if re.search(rf"\b{s}\b", text)]
        assert found == [], found
    for name in ("human-belief KL", "LEAPT-GRU", "LEAPT-Transformer", "Fetch-Tool", "Bonferroni"):
        assert name in md


def test_query_policy_text_uses_display_names(tmp_path):
    """The query-policy section of the committed active-robot study (its first participants, one
    per condition order: results_env.py), as the report shows it: every measure, method, policy
    and p adjustment by its display name, none by its code name."""
    folder = copy_active_slice(tmp_path / "active")
    session = load_session(folder)
    blocks, _ = query_policy_section(load_results(folder, session), session, session.methods, "results.csv")
    texts = [t for b in blocks for t in (b.text, b.caption, *(b.headers or []), *(c for r in b.rows or [] for c in r))
             if t]
    code = [*names.METHODS, *MEASURE_NAMES, "information_gain", "bonf", "bayes"]
    assert [(c, t) for t in texts for c in code if re.search(rf"\b{c}\b", t)] == []
    shown = " ".join(texts)
    beliefs = {o.get("belief") for c in session.design["conditions"] for o in c.get("options", {}).values()
               if o.get("policy") == "information_gain"}
    model_beliefs = sorted(beliefs - {"bayes", None})
    assert model_beliefs  # the active study has a model-driven robot: its belief is a method
    for name in (*MEASURE_NAMES.values(), "information gain (Bayes)", "Bonferroni-adjusted",
                 *(f"information gain ({names.display(m)})" for m in model_beliefs)):
        assert name in shown, name


def test_blocks_of_a_report_have_numbers(tmp_path):
    rec = write_demo_results(tmp_path / "r", seed=0, n_participants=4, episodes=1, steps=3)
    _, blocks = build_blocks(rec)
    shown = [b for b in blocks if b.kind in ("table", "rrd", "image")]
    assert all(b.label and b.caption for b in shown)
    assert all(b.note for b in shown if b.kind == "image")
    assert io.BytesIO(next(b.png for b in shown if b.kind == "image")).read(8) == b"\x89PNG\r\n\x1a\n"


def test_figures_of_an_earlier_report_are_its_own_without_report_md(tmp_path):
    """`run --fresh` removes report.md and the PNGs of the earlier report: the SVGs left beside
    them carry the report's mark in their metadata and are rewritten; a foreign SVG is refused."""
    rec = write_demo_results(tmp_path / "r", seed=0, n_participants=4, episodes=1, steps=3)
    md, _ = write_report(rec)
    md.unlink()
    for png in (rec / "figures").glob("*.png"):
        png.unlink()
    assert write_report(rec)[0].is_file()
    md.unlink()
    (rec / "figures" / "fetch_tool_box.svg").write_text("<svg xmlns='http://www.w3.org/2000/svg'/>")
    with pytest.raises(UserError, match="fetch_tool_box.svg exists and was not written by"):
        write_report(rec)
