"""Key-log format: round trip, crash safety and every way a log can be bad for replay."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from participants.base import AnswerOption, QueryPrompt
from participants.keylog import (
    FORMAT_VERSION,
    KeyEvent,
    KeyLogError,
    KeyLogHeader,
    KeyLogWriter,
    read_keylog,
)
from participants.replay import ReplayParticipant

OPTIONS = (
    AnswerOption("nothing", "nothing", "n"),
    AnswerOption("colour:brown", "brown", "b"),
    AnswerOption("colour:white", "white", "w"),
)


def prompt(episode: int, step: int, query: str = "colour") -> QueryPrompt:
    return QueryPrompt(task="fetch_tool", episode=episode, step=step, query=query,
                       text="What colour is it?", options=OPTIONS, honest_answer="colour:brown")


def header(**kw) -> KeyLogHeader:
    base = {"task": "fetch_tool", "participant": "P99", "protocol_checksum": "abc",
            "seeds": {"base": 3, "episodes": [3, 4]}}
    base.update(kw)
    return KeyLogHeader(**base)


EVENTS = [
    KeyEvent(0.5, 0, 0, "colour", "x"),
    KeyEvent(1.25, 0, 0, "colour", "b", "colour:brown", 1.25),
    KeyEvent(2.0, 0, 1, "colour", "w", "colour:white", 0.5),
    KeyEvent(3.0, 1, 0, "colour", "n", "nothing", 0.75),
]


def write_log(path: Path, events=EVENTS, **kw) -> Path:
    w = KeyLogWriter(path, header(**kw))
    for e in events:
        w.write(e)
    w.close()
    return path


def lines(path: Path) -> list[dict]:
    return [json.loads(s) for s in path.read_text().splitlines()]


def rewrite(path: Path, objs: list[dict]) -> None:
    path.write_text("".join(json.dumps(o) + "\n" for o in objs))


def test_round_trip_and_replay(tmp_path):
    p = write_log(tmp_path / "a.jsonl")
    log = read_keylog(p)
    assert log.header == header()
    assert [(e.t, e.key, e.symbol, e.rt) for e in log.events] == [
        (e.t, e.key, e.symbol, e.rt) for e in EVENTS]
    assert [e.line for e in log.events] == [2, 3, 4, 5]
    assert len(log.answers) == 3
    r = ReplayParticipant(p, task="fetch_tool", protocol_checksum="abc")
    got = [r.answer(prompt(0, 0)), r.answer(prompt(0, 1)), r.answer(prompt(1, 0))]
    assert [(g.symbol, g.response_time) for g in got] == [
        ("colour:brown", 1.25), ("colour:white", 0.5), ("nothing", 0.75)]
    r.assert_consumed()
    assert r.participant_id == "P99"


def test_recorded_pace_waits_the_recorded_times(tmp_path):
    waits: list[float] = []
    r = ReplayParticipant(write_log(tmp_path / "a.jsonl"), pace=1.0, sleep=waits.append)
    r.answer(prompt(0, 0))
    r.answer(prompt(0, 1))
    assert waits == [1.25, 0.5]
    fast: list[float] = []
    r = ReplayParticipant(write_log(tmp_path / "b.jsonl"), pace=0.0, sleep=fast.append)
    r.answer(prompt(0, 0))
    assert fast == []


def test_writer_refuses_overwrite_and_time_going_back(tmp_path):
    p = write_log(tmp_path / "a.jsonl")
    with pytest.raises(FileExistsError):
        KeyLogWriter(p, header())
    w = KeyLogWriter(tmp_path / "b.jsonl", header())
    w.write(KeyEvent(2.0, 0, 0, "colour", "x"))
    with pytest.raises(ValueError):
        w.write(KeyEvent(1.0, 0, 0, "colour", "x"))
    w.close()


def test_every_line_is_on_disk_before_close(tmp_path):
    p = tmp_path / "a.jsonl"
    w = KeyLogWriter(p, header())
    w.write(EVENTS[1])
    assert len(read_keylog(p).answers) == 1  # readable while still open
    w.close()


def expect_error(path: Path, line: int, *words: str, **kw) -> KeyLogError:
    with pytest.raises(KeyLogError) as info:
        r = ReplayParticipant(path, **kw)
        for ep, st in [(0, 0), (0, 1), (1, 0)]:
            r.answer(prompt(ep, st))
    err = info.value
    msg = str(err)
    assert f"{path}:{line}" in msg, msg
    for w in words:
        assert w in msg, msg
    assert isinstance(err, ValueError)
    return err


def test_wrong_format_version(tmp_path):
    p = write_log(tmp_path / "a.jsonl")
    objs = lines(p)
    objs[0]["version"] = FORMAT_VERSION + 1
    rewrite(p, objs)
    expect_error(p, 1, "version", str(FORMAT_VERSION + 1))


def test_log_for_another_task_or_protocol(tmp_path):
    p = write_log(tmp_path / "a.jsonl", task="table_assembly")
    expect_error(p, 1, "task", "table_assembly", "fetch_tool", task="fetch_tool")
    q = write_log(tmp_path / "b.jsonl")
    expect_error(q, 1, "protocol", "abc", "def", task="fetch_tool", protocol_checksum="def")


def test_missing_step(tmp_path):
    p = write_log(tmp_path / "a.jsonl", events=[EVENTS[1], EVENTS[3]])
    expect_error(p, 3, "missing step", "episode 0 step 1")


def test_log_ending_early_is_a_missing_step(tmp_path):
    p = write_log(tmp_path / "a.jsonl", events=EVENTS[:3])
    expect_error(p, 5, "missing step", "episode 1 step 0")


def test_unknown_key(tmp_path):
    p = write_log(tmp_path / "a.jsonl")
    objs = lines(p)
    objs[3]["key"] = "q"
    rewrite(p, objs)
    expect_error(p, 4, "unknown key", "'q'")


def test_times_out_of_order(tmp_path):
    p = write_log(tmp_path / "a.jsonl")
    objs = lines(p)
    objs[3]["t"] = 0.1
    rewrite(p, objs)
    expect_error(p, 4, "out of order")


def test_truncated_last_line_keeps_the_answers_before_it(tmp_path):
    p = write_log(tmp_path / "a.jsonl")
    text = p.read_text()
    p.write_text(text[: len(text) - 12])  # cut into the last event
    with pytest.raises(KeyLogError) as info:
        read_keylog(p)
    err = info.value
    assert f"{p}:5" in str(err) and "truncated" in str(err) and "2 answer(s)" in str(err)
    assert [e.symbol for e in err.kept] == ["colour:brown", "colour:white"]
    # tolerated: the kept answers replay, the cut one is reported as missing
    r = ReplayParticipant(p, tolerate_truncation=True)
    assert r.answer(prompt(0, 0)).symbol == "colour:brown"
    assert r.answer(prompt(0, 1)).symbol == "colour:white"
    with pytest.raises(KeyLogError, match="missing step.*truncated"):
        r.answer(prompt(1, 0))


def test_corrupt_middle_line_and_bad_fields(tmp_path):
    p = write_log(tmp_path / "a.jsonl")
    raw = p.read_text().splitlines()
    raw[2] = raw[2][:10]
    p.write_text("\n".join(raw) + "\n")
    expect_error(p, 3, "not valid JSON")
    objs = lines(write_log(tmp_path / "b.jsonl"))
    del objs[2]["step"]
    rewrite(tmp_path / "b.jsonl", objs)
    expect_error(tmp_path / "b.jsonl", 3, "lacks field 'step'")
    objs = lines(write_log(tmp_path / "c.jsonl"))
    objs[2]["rt"] = None
    rewrite(tmp_path / "c.jsonl", objs)
    expect_error(tmp_path / "c.jsonl", 3, "symbol and rt")


def test_query_mismatch_and_unasked_answers(tmp_path):
    p = write_log(tmp_path / "a.jsonl")
    r = ReplayParticipant(p)
    with pytest.raises(KeyLogError, match=r"a\.jsonl:4: answers query 'colour'"):
        r.answer(prompt(0, 0))
        r.answer(prompt(0, 1, query="type"))
    r = ReplayParticipant(p)
    r.answer(prompt(0, 0))
    with pytest.raises(KeyLogError, match=r":4: 2 recorded answer\(s\) were never asked for"):
        r.assert_consumed()
    with pytest.raises(KeyLogError, match="never asked for"):
        ReplayParticipant(p).answer(prompt(0, 1))


def test_empty_file_and_missing_file(tmp_path):
    (tmp_path / "e.jsonl").write_text("")
    with pytest.raises(KeyLogError, match=r"e\.jsonl:1: the file is empty"):
        read_keylog(tmp_path / "e.jsonl")
    with pytest.raises(KeyLogError, match="cannot be read"):
        read_keylog(tmp_path / "none.jsonl")


@pytest.mark.parametrize("log", sorted((Path(__file__).resolve().parents[1] / "participants" / "logs")
                                       .glob("*.jsonl")), ids=lambda p: p.stem)
def test_shipped_pilot_logs_replay_to_their_recorded_results(tmp_path, log):
    from study.session.dialogue import run_episodes
    from study.tasks import make_policy, make_task

    kl = read_keylog(log)
    assert kl.header.participant in ("P11", "P12") and len(kl.header.seeds["episodes"]) == 4
    task = make_task(kl.header.task)
    replay = ReplayParticipant(kl, task=kl.header.task)
    run_episodes(task, make_policy(task), replay, kl.header.seeds["episodes"], tmp_path / "r.csv")
    task.close()
    replay.assert_consumed()
    assert (tmp_path / "r.csv").read_bytes() == log.with_suffix(".csv").read_bytes()


def test_pilot_logs_are_shipped():
    logs = sorted(p.name for p in (Path(__file__).resolve().parents[1] / "participants" / "logs")
                  .glob("*.jsonl"))
    assert logs == [f"{p}_{t}.jsonl" for p in ("P11", "P12") for t in ("fetch_tool", "table_assembly")]


# ---- version 2: the device, the practice episode, the server's time; resuming a log -----------
WEB_EVENTS = [
    KeyEvent(1.0, -1, 1, "colour", "b", "colour:brown", 0.8, server_rt=0.9, via="click"),
    KeyEvent(2.0, 0, 1, "colour", "w", "colour:white", 0.6, server_rt=0.7, via="key"),
]


def test_version_2_round_trip_with_practice_and_server_times(tmp_path):
    p = write_log(tmp_path / "w.jsonl", events=WEB_EVENTS, device="web", seeds={"episodes": [3], "practice": 9})
    raw = lines(p)
    assert raw[0]["version"] == FORMAT_VERSION == 2 and raw[0]["device"] == "web"
    log = read_keylog(p)
    assert log.header.device == "web" and log.events == WEB_EVENTS
    assert [e.practice for e in log.events] == [True, False]
    r = ReplayParticipant(p)
    assert r.answer(prompt(-1, 1)).response_time == 0.8  # the practice episode comes first
    assert r.answer(prompt(0, 1)).symbol == "colour:white"
    r.assert_consumed(1)
    keyboard = lines(write_log(tmp_path / "k.jsonl", events=EVENTS[:2]))
    assert keyboard[0]["device"] == "keyboard" and set(keyboard[2]) == {"t", "episode", "step", "query", "key",
                                                                        "symbol", "rt"}  # as in version 1


def test_version_1_logs_read_and_keep_their_rules(tmp_path):
    p = write_log(tmp_path / "a.jsonl")
    objs = lines(p)
    objs[0]["version"] = 1
    del objs[0]["device"]
    rewrite(p, objs)
    assert read_keylog(p).header.device == "keyboard" and len(read_keylog(p).answers) == 3
    objs[2]["server_rt"] = 0.5  # a version-2 field in a version-1 log
    rewrite(p, objs)
    expect_error(p, 3, "unknown event field", "server_rt")
    objs[2].pop("server_rt")
    objs[2]["episode"] = -1  # the practice episode is version 2's
    rewrite(p, objs)
    expect_error(p, 3, "negative")


@pytest.mark.parametrize(("field", "value", "words"), [
    ("episode", -2, "-1, the practice episode"), ("server_rt", -0.1, "negative"), ("server_rt", 1e999, "finite"),
    ("via", "voice", "'via'"),
])
def test_bad_version_2_fields(tmp_path, field, value, words):
    p = write_log(tmp_path / "w.jsonl", events=WEB_EVENTS, device="web")
    objs = lines(p)
    objs[1][field] = value
    p.write_text("".join(json.dumps(o) + "\n" for o in objs).replace("Infinity", "1e999"))
    with pytest.raises(KeyLogError, match=words):
        read_keylog(p)


def test_a_resumed_writer_appends_after_the_answers_and_cuts_a_torn_line(tmp_path):
    p = write_log(tmp_path / "a.jsonl", events=EVENTS[:3])
    p.write_bytes(p.read_bytes() + b'{"t": 2.5, "episode": 1, "st')  # the power went mid-line
    w = KeyLogWriter(p, header(), resume=True)
    assert w.resumed is not None and len(w.resumed.answers) == 2 and w.last_t == 2.0
    w.write(EVENTS[3])
    w.close()
    assert [e.key for e in read_keylog(p).events] == ["x", "b", "w", "n"]  # whole, in order
    with pytest.raises(KeyLogError, match="cannot be resumed"):
        KeyLogWriter(p, header(participant="P98"), resume=True)
    fresh = KeyLogWriter(tmp_path / "new.jsonl", header(), resume=True)  # nothing there yet: a new log
    assert fresh.resumed is None and fresh.last_t == 0.0
    fresh.close()


def test_resumed_answers_are_given_back_before_the_live_ones(tmp_path):
    from participants.replay import ResumedAnswers

    given = ResumedAnswers(read_keylog(write_log(tmp_path / "a.jsonl", events=EVENTS[:3])))
    assert given.pending and given.answer(prompt(0, 0)).symbol == "colour:brown"
    assert given.answer(prompt(0, 1)).symbol == "colour:white" and not given.pending
    assert given.answer(prompt(1, 0)) is None  # the person takes over here
    assert not ResumedAnswers(None).pending


def _unbound_protocol(tmp_path: Path, extra: str = "") -> Path:
    root = Path(__file__).resolve().parents[1]
    objs = lines(root / "participants" / "logs" / "P11_fetch_tool.jsonl")
    objs[0]["protocol_checksum"] = "unbound"  # recorded without --protocol
    rewrite(tmp_path / "P11.jsonl", objs)
    path = tmp_path / "p.toml"
    path.write_text('[study]\nid = "u"\ntasks = ["fetch_tool"]\nmethods = ["leapt_gru", "baseline_d"]\n'
                    'episodes_per_task = 4\n\n[robot.fetch_tool]\norder = ["colour", "type"]\n\n'
                    f'[[participants]]\nid = "P11"\nkind = "keylog"\nseed = 11\nkeylogs = {{ fetch_tool = "P11.jsonl" }}\n{extra}')
    return path


def test_an_unbound_log_is_refused_saying_so_and_accepted_when_the_protocol_says(tmp_path):
    from study.errors import UserError
    from study.session.enrolment import check_keylogs, dry_replay
    from study.session.protocol.load import load_protocol

    with pytest.raises(UserError) as info:
        check_keylogs(load_protocol(_unbound_protocol(tmp_path)))
    msg = str(info.value)
    assert "unbound" in msg and 'recorded_under = "unbound"' in msg and "checksum differs" not in msg
    accepted = load_protocol(_unbound_protocol(tmp_path, 'recorded_under = "unbound"\n'))
    check_keylogs(accepted)
    dry_replay(accepted)  # every answer still checked against the task and the robot
