"""Key logs: every problem, including those only a replay finds, is refused up front by `run`
(a dry replay needs no models), with exit 2 and one sentence naming the log file and line
(docs/RELIABILITY.md, "Input kinds"). A valid log still passes."""

from __future__ import annotations

import json
import math

import pytest
from reliability_env import keylog_study, lines, one_sentence, write_lines

from participants.keylog import KeyLogError, read_keylog
from participants.replay import ReplayParticipant
from study.cli import main
from study.session.enrolment import check_keylogs, dry_replay
from study.session.protocol.load import load_protocol


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """kl.toml with participant K01 and its valid fetch_tool log: 2 episodes, 3 answers."""
    proto, logs = keylog_study(tmp_path_factory.mktemp("kl"), ("fetch_tool",), episodes=2)
    log = logs["fetch_tool"]
    assert [(o["episode"], o["step"]) for o in lines(log)[1:]] == [(0, 1), (1, 1), (1, 2)]
    return proto, log


def edit_field(n: int, **changes):
    """Set fields of line n (1-based)."""
    def edit(objs: list) -> list:
        objs[n - 1] = {**objs[n - 1], **changes}
        return objs
    return edit


def answer(episode: int, step: int, query: str = "type", key: str = "t", symbol: str = "type:table"):
    return {"t": 50.0, "episode": episode, "step": step, "query": query, "key": key, "symbol": symbol, "rt": 1.0}


def header(**seeds):
    def edit(objs: list) -> list:
        objs[0] = {**objs[0], "seeds": {**objs[0]["seeds"], **seeds}}
        return objs
    return edit


def with_rt_text(n: int, value: str):
    """Line n with its rt written as raw JSON text (NaN, Infinity, 1e999)."""
    def edit(objs: list) -> list:
        o = dict(objs[n - 1])
        o["rt"] = "@RT@"
        objs[n - 1] = json.dumps(o).replace('"@RT@"', value)
        return objs
    return edit


# (case, edit of the valid log's lines, line number named, words of the message)
BAD = [
    # 6: what only a replay finds
    ("unknown key", edit_field(2, key="§"), 2, "unknown key"),
    ("key and symbol disagree", edit_field(2, symbol="colour:white"), 2, "means"),
    ("wrong query", edit_field(2, query="type"), 2, "answers query 'type'"),
    ("missing step", lambda o: o[:3], 4, "missing step"),
    ("header only", lambda o: o[:1], 2, "missing step"),
    ("extra trailing answer", lambda o: [*o, answer(1, 4)], 5, "never asked for"),
    ("two answers to one query", lambda o: [*o[:3], o[2], o[3]], 4, "never asked for"),
    # 7: header seeds of the wrong type
    ("seeds.episodes an int", header(episodes=11000), 1, "seeds.episodes"),
    ("seeds.episodes null", header(episodes=None), 1, "seeds.episodes"),
    ("seeds.session a string", header(session="11"), 1, "seeds.session"),
    ("seeds.episodes negative", header(episodes=[-1, 11001]), 1, "seeds.episodes"),
    # 8: non-finite and out-of-range numbers
    ("NaN rt", with_rt_text(2, "NaN"), 2, "NaN"),
    ("Infinity rt", with_rt_text(2, "Infinity"), 2, "Infinity"),
    ("rt overflowing to inf", with_rt_text(2, "1e999"), 2, "response time"),
    ("rt of a year", edit_field(2, rt=3.2e7), 2, "response time"),
    ("NaN t", lambda o: [*o[:2], json.dumps(o[2]).replace(f"\"t\": {o[2]['t']}", "\"t\": NaN"), *o[3:]], 3, "NaN"),
    ("negative t", edit_field(2, t=-1.0), 2, "time t"),
    ("negative step", edit_field(2, step=-1), 2, "'step'"),
    ("negative episode", edit_field(2, episode=-1), 2, "'episode'"),
]


def _run(capsys, proto, tmp_path):
    out = tmp_path / "out"
    rc = main(["run", str(proto), "--out", str(out), "--models", str(tmp_path / "no-models")])
    return rc, capsys.readouterr().err, out


@pytest.mark.parametrize("case, edit, line, words", BAD, ids=[c[0] for c in BAD])
def test_bad_key_log_is_refused_before_any_work(study, tmp_path, capsys, case, edit, line, words):
    proto, log = study
    good = log.read_bytes()
    try:
        write_lines(log, edit(lines(log)))
        rc, err, out = _run(capsys, proto, tmp_path)
    finally:
        log.write_bytes(good)
    assert rc == 2
    one_sentence(err, f"{log}:{line}", words)
    assert not out.exists()


def test_valid_log_passes_and_replays_fully(study, tmp_path, capsys):
    proto, log = study
    protocol = load_protocol(proto)
    check_keylogs(protocol)
    dry_replay(protocol)  # raises on any problem
    # ... and `run` gets past every key-log check to the models, which this test does not have
    rc, err, out = _run(capsys, proto, tmp_path)
    assert rc == 2 and "no trained models" in err and str(log) not in err


def test_a_log_with_more_episodes_than_the_protocol_runs_is_fine(tmp_path):
    proto, logs = keylog_study(tmp_path, ("fetch_tool",), episodes=2)
    proto.write_text(proto.read_text().replace("episodes_per_task = 2", "episodes_per_task = 1"))
    # the header's checksum is of the 2-episode protocol: rebind the log to the edited one
    import hashlib

    objs = lines(logs["fetch_tool"])
    objs[0]["protocol_checksum"] = hashlib.sha256(proto.read_bytes()).hexdigest()
    write_lines(logs["fetch_tool"], objs)
    dry_replay(load_protocol(proto))


def test_assert_consumed_counts_only_the_episodes_run(study):
    _, log = study
    replay = ReplayParticipant(log)
    with pytest.raises(KeyLogError, match="3 recorded answer"):
        replay.assert_consumed()
    with pytest.raises(KeyLogError, match="1 recorded answer"):
        replay.assert_consumed(episodes=1)
    assert replay.assert_consumed(episodes=0) is None


def test_reader_refuses_non_finite_numbers_directly(tmp_path, study):
    _, log = study
    for text in ("NaN", "-Infinity", "1e400"):
        bad = tmp_path / "bad.jsonl"
        write_lines(bad, with_rt_text(2, text)(lines(log)))
        with pytest.raises(KeyLogError, match=r":2: "):
            read_keylog(bad)
    assert all(math.isfinite(e.rt) for e in read_keylog(log).answers)
