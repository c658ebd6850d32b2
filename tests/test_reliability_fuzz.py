"""Property-based tests (hypothesis) for the three kinds of user input: protocol files, key logs
and stats CSVs. No input produces a traceback: every refusal is a one-sentence UserError (exit
2), and valid inputs still load, replay or analyse. Bounded for CI: a fixed example budget per
test and a per-example deadline; `HYPOTHESIS_PROFILE=explore` runs many more, randomly."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pandas as pd
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reliability_env import keylog_study, lines, write_lines

from study.cli import main
from study.errors import UserError
from study.session.enrolment import check_keylogs, dry_replay
from study.session.protocol.load import load_protocol

settings.register_profile("ci", max_examples=40, deadline=3000, derandomize=True, database=None,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
settings.register_profile("explore", max_examples=1000, deadline=None, database=None,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

SMOKE = (Path(__file__).resolve().parents[1] / "protocols" / "smoke.toml").read_text()


def one_line(err: UserError, path: Path) -> None:
    msg = str(err)
    assert "\n" not in msg and str(path) in msg, msg


# ---- protocol files ------------------------------------------------------------------------------
def toml_value() -> st.SearchStrategy[str]:
    """TOML literals of every type, with edge values."""
    ints = st.one_of(st.integers(-2**63, 2**63 - 1), st.sampled_from([0, 1, -1, 2**32, 1024, 1025]))
    floats = st.one_of(st.floats(allow_nan=False, allow_infinity=False).map(repr),
                       st.sampled_from(["nan", "inf", "-inf", "1e9", "0.5", "1.5", "-0.0"]))
    strings = st.text(max_size=12).map(lambda s: json.dumps(s))  # a JSON string is a TOML basic string
    scalars = st.one_of(ints.map(str), floats, strings, st.sampled_from(["true", "false"]))
    lists = st.lists(scalars, max_size=3).map(lambda xs: "[" + ", ".join(xs) + "]")
    tables = st.dictionaries(st.sampled_from(["order", "x", "seed", "error_rate", "rt_median"]), scalars,
                             max_size=2).map(lambda d: "{ " + ", ".join(f"{k} = {v}" for k, v in d.items()) + " }")
    return st.one_of(scalars, lists, tables)


KEYS = ["id", "seed", "tasks", "methods", "episodes_per_task", "particles", "counterbalance",
        "model_preset", "description"]
TARGETS = [*(("study", k) for k in KEYS), ("S01", "id"), ("S01", "seed"), ("S01", "kind"), ("S02", "params"),
           ("S01", "keylogs"), ("robot", "fetch_tool"), ("robot", "table_assembly")]


def mutate(text: str, where: tuple[str, str], value: str) -> str:
    """Set one key of the smoke protocol to `value` (adding the key if absent)."""
    section, key = where
    if section == "robot":
        return text.replace("[[participants]]", f"[robot]\n{key} = {value}\n\n[[participants]]", 1)
    if section == "study":
        lines_ = text.split("\n")
        i0 = lines_.index("[study]")
        for i in range(i0 + 1, len(lines_)):
            if lines_[i].startswith(f"{key} ="):
                lines_[i] = f"{key} = {value}"
                return "\n".join(lines_)
        lines_.insert(i0 + 1, f"{key} = {value}")
        return "\n".join(lines_)
    pid = section
    head = f'id = "{pid}"'
    block_start = text.index(head)
    if key == "id":
        return text.replace(head, f"id = {value}", 1)
    end = text.find("[[participants]]", block_start)
    end = len(text) if end < 0 else end
    block = [ln for ln in text[block_start:end].split("\n") if not ln.startswith(f"{key} =")]
    block.insert(1, f"{key} = {value}")
    return text[:block_start] + "\n".join(block) + text[end:]


@given(where=st.sampled_from(TARGETS), value=toml_value())
def test_any_protocol_value_loads_or_is_one_sentence(tmp_path, where, value):
    f = tmp_path / "p.toml"
    f.write_text(mutate(SMOKE, where, value))
    try:
        p = load_protocol(f)
        check_keylogs(p)
    except UserError as err:
        one_line(err, f)
        return
    # accepted: every value is one the session can use
    assert 1 <= p.episodes_per_task <= 1000 and 1 <= p.particles <= 1024 and p.seed >= 0
    assert all(s.seed >= 0 and "/" not in s.id and s.id not in (".", "..") for s in p.participants)
    assert all(math.isfinite(v) for s in p.participants for v in s.params.values())


@given(data=st.binary(max_size=300) | st.text(max_size=300).map(str.encode))
def test_any_bytes_as_protocol_exit_2(tmp_path, data):
    f = tmp_path / "p.toml"
    f.write_bytes(data)
    assert main(["run", str(f), "--out", str(tmp_path / "out")]) == 2
    assert not (tmp_path / "out").exists()


@given(episodes=st.integers(1, 1000), particles=st.integers(1, 1024), seed=st.integers(0, 2**32 - 1),
       rate=st.floats(0, 1), rt=st.floats(0.01, 3600))
def test_valid_protocols_load_with_their_values(tmp_path, episodes, particles, seed, rate, rt):
    text = (SMOKE.replace("episodes_per_task = 1", f"episodes_per_task = {episodes}")
            .replace("particles = 8", f"particles = {particles}").replace("seed = 7", f"seed = {seed}")
            .replace("error_rate = 0.2", f"error_rate = {rate!r}, rt_median = {rt!r}"))
    f = tmp_path / "p.toml"
    f.write_text(text)
    p = load_protocol(f)
    assert (p.episodes_per_task, p.particles, p.seed) == (episodes, particles, seed)
    assert p.participants[1].params["error_rate"] == rate and p.participants[1].params["rt_median"] == rt


# ---- key logs ----------------------------------------------------------------------------------
_STUDY: dict[str, object] = {}


def _kl(tmp_path_factory=None) -> tuple[Path, Path, bytes]:
    if not _STUDY:
        import tempfile

        root = Path(tempfile.mkdtemp(prefix="fuzz_kl_"))
        proto, logs = keylog_study(root, ("fetch_tool",), episodes=2)
        _STUDY.update(proto=proto, log=logs["fetch_tool"], good=logs["fetch_tool"].read_bytes())
    return _STUDY["proto"], _STUDY["log"], _STUDY["good"]  # type: ignore[return-value]


json_values = st.recursive(st.none() | st.booleans() | st.integers(-10**20, 10**20) | st.floats() | st.text(max_size=8),
                           lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=6), c, max_size=3),
                           max_leaves=6)
FIELDS = ["t", "episode", "step", "query", "key", "symbol", "rt"]
HEADER_FIELDS = ["format", "version", "task", "protocol_checksum", "participant", "seeds"]

edits = st.one_of(
    st.tuples(st.just("field"), st.integers(2, 4), st.sampled_from(FIELDS), json_values),
    st.tuples(st.just("header"), st.just(1), st.sampled_from(HEADER_FIELDS), json_values),
    st.tuples(st.just("seeds"), st.just(1), st.sampled_from(["session", "episodes"]), json_values),
    st.tuples(st.just("drop"), st.integers(1, 4), st.just(""), st.none()),
    st.tuples(st.just("dup"), st.integers(2, 4), st.just(""), st.none()),
    st.tuples(st.just("raw"), st.integers(1, 4), st.just(""), st.text(max_size=20)),
    st.tuples(st.just("cut"), st.integers(0, 400), st.just(""), st.none()),
)


def apply(good: bytes, edit: tuple) -> bytes:
    kind, n, name, value = edit
    if kind == "cut":
        return good[:n]
    try:
        objs: list = [json.loads(ln) for ln in good.decode().splitlines()]
    except ValueError:  # an earlier edit left it unparsable: nothing structural to edit
        return good
    if not objs:
        return good
    n = (n - 1) % len(objs) + 1
    if kind in ("field", "header", "seeds"):
        target = objs[0 if kind != "field" else n - 1]
        if kind == "seeds":
            target = target.get("seeds") if isinstance(target, dict) else None
        if isinstance(target, dict):
            target[name] = value
    elif kind == "drop":
        del objs[n - 1]
    elif kind == "dup":
        objs.insert(n, objs[n - 1])
    elif kind == "raw":
        objs[n - 1] = value
    return "".join((o if isinstance(o, str) else json.dumps(o)) + "\n" for o in objs).encode()


@given(edits=st.lists(edits, min_size=1, max_size=3))
def test_any_key_log_edit_replays_or_is_one_sentence(edits):
    proto, log, good = _kl()
    data = good
    for e in edits:
        data = apply(data, e)
    try:
        log.write_bytes(data)
        p = load_protocol(proto)
        check_keylogs(p)
        dry_replay(p)
    except UserError as err:
        one_line(err, log)
    finally:
        log.write_bytes(good)


def test_the_unedited_key_log_replays():
    proto, log, good = _kl()
    assert lines(log)[0]["participant"] == "K01"
    p = load_protocol(proto)
    check_keylogs(p)
    dry_replay(p)
    write_lines(log, lines(log))  # unchanged round trip
    assert log.read_bytes() == good


# ---- stats CSVs ----------------------------------------------------------------------------------
cells = st.one_of(st.floats(allow_subnormal=True), st.sampled_from(["", "NaN", "abc", "1e999", "-0", " 3 "]),
                  st.integers(-10**30, 10**30))


@given(n=st.integers(1, 6), k=st.integers(1, 4), values=st.lists(cells, min_size=24, max_size=24),
       drop=st.lists(st.integers(0, 23), max_size=3), dup=st.booleans())
def test_any_stats_table_analyses_or_exits_2(tmp_path, n, k, values, drop, dup):
    rows = [(f"s{i}", f"c{j}", values[i * k + j]) for i in range(n) for j in range(k)]
    rows = [r for idx, r in enumerate(rows) if idx not in drop] + (rows[:1] if dup else [])
    f = tmp_path / "t.csv"
    pd.DataFrame(rows, columns=["subject", "cond", "y"]).to_csv(f, index=False)
    out = tmp_path / "r.json"
    rc = main(["stats", str(f), "--dv", "y", "--within", "cond", "--subject", "subject", "--json",
               "--out", str(out), "--force"])
    assert rc in (0, 2)
    if rc == 0:
        def refuse(name):
            raise AssertionError(name)
        res = json.loads(out.read_text(), parse_constant=refuse)
        assert res["input"]["n_subjects"] >= 2 and res["anova"]["F"] >= 0


@given(n=st.integers(3, 40), k=st.integers(2, 5), seed=st.integers(0, 2**16),
       scale=st.sampled_from([1e-12, 1e-3, 1.0, 1e4, 1e12]))
def test_valid_stats_tables_always_analyse(tmp_path, n, k, seed, scale):
    y = (np.random.default_rng(seed).normal(size=(n, k)) + np.arange(k)) * scale
    f = tmp_path / "t.csv"
    pd.DataFrame({"subject": np.repeat([f"s{i}" for i in range(n)], k), "cond": np.tile([f"c{j}" for j in range(k)], n),
                  "y": y.ravel()}).to_csv(f, index=False)
    out = tmp_path / "r.json"
    assert main(["stats", str(f), "--dv", "y", "--within", "cond", "--subject", "subject", "--json",
                 "--out", str(out), "--force"]) == 0
    res = json.loads(out.read_text())
    assert res["input"]["n_subjects"] == n and 0.0 <= res["anova"]["p"] <= 1.0
