"""Protocol files: every bad value is refused before any work, with exit 2 and one sentence that
names the file and the key (docs/RELIABILITY.md, "Input kinds"). Valid edge values still load."""

from __future__ import annotations

from pathlib import Path

import pytest
from reliability_env import one_sentence

from study.cli import main
from study.session.protocol.load import MAX_SEED, load_protocol

SMOKE = (Path(__file__).resolve().parents[1] / "protocols" / "smoke.toml").read_text()
PARTICIPANTS = "[[participants]]\nid = \"S01\""


def robot(table: str):
    """An edit adding a robot section before the participants."""
    return lambda s: s.replace(PARTICIPANTS, f"{table}\n\n{PARTICIPANTS}", 1)


def sub(old: str, new: str):
    def edit(s: str) -> str:
        assert old in s, old
        return s.replace(old, new, 1)
    return edit


S02_KEYLOG = 'kind = "keylog"\nseed = 2\nkeylogs = { fetch_tool = "LOG", table_assembly = "LOG" }'


def keylog_s02(log: str):
    def edit(s: str) -> str:
        s = s.replace("params = { error_rate = 0.2, coarse_rate = 0.3 }", "")
        return s.replace('kind = "scripted"\nseed = 2', S02_KEYLOG.replace("LOG", log))
    return edit


# (case, edit of protocols/smoke.toml, the key the message must name)
BAD = [
    # a study id that is a path, an unknown key, a value out of range
    ("study id ..", sub('id = "smoke"', 'id = ".."'), "[study.id]"),
    ("study id .", sub('id = "smoke"', 'id = "."'), "[study.id]"),
    ("study id with slash", sub('id = "smoke"', 'id = "a/b"'), "[study.id]"),
    ("unknown study key", sub("seed = 7", "seed = 7\nbogus = 1"), "[study.bogus]"),
    ("zero episodes", sub("episodes_per_task = 1", "episodes_per_task = 0"), "[study.episodes_per_task]"),
    # participant ids that are paths, empty, hidden, hold NUL or repeat another
    ("id escapes --out", sub('id = "S01"', 'id = "../../etc/x"'), "[participants[0].id]"),
    ("id with slash", sub('id = "S01"', 'id = "a/b"'), "[participants[0].id]"),
    ("empty id", sub('id = "S01"', 'id = ""'), "[participants[0].id]"),
    ("hidden-file id", sub('id = "S01"', 'id = ".S01"'), "[participants[0].id]"),
    ("NUL in id", sub('id = "S01"', 'id = "S\\u00001"'), "[participants[0].id]"),
    ("id with space", sub('id = "S01"', 'id = "S 01"'), "[participants[0].id]"),
    ("id of 65 characters", sub('id = "S01"', f'id = "{"S" * 65}"'), "[participants[0].id]"),
    ("duplicate id", sub('id = "S02"', 'id = "S01"'), "[participants[1].id]"),
    # values that used to fail only after training
    ("error rate 1.5", sub("error_rate = 0.2", "error_rate = 1.5"), "[participants[1].params.error_rate]"),
    ("NaN error rate", sub("error_rate = 0.2", "error_rate = nan"), "[participants[1].params.error_rate]"),
    ("negative rt_min", sub("coarse_rate = 0.3", "coarse_rate = 0.3, rt_min = -1"), "[participants[1].params.rt_min]"),
    ("zero rt_median", sub("coarse_rate = 0.3", "coarse_rate = 0.3, rt_median = 0"), "[participants[1].params.rt_median]"),
    ("infinite rt_median", sub("coarse_rate = 0.3", "coarse_rate = 0.3, rt_median = inf"), "[participants[1].params.rt_median]"),
    ("huge rt_sigma", sub("coarse_rate = 0.3", "coarse_rate = 0.3, rt_sigma = 1e9"), "[participants[1].params.rt_sigma]"),
    ("bool param", sub("error_rate = 0.2", "error_rate = true"), "[participants[1].params.error_rate]"),
    ("unknown robot option", robot("[robot.fetch_tool]\ncolour_first = true"), "[robot.fetch_tool.colour_first]"),
    ("unknown query in order", robot('[robot.fetch_tool]\norder = ["size"]'), "[robot.fetch_tool.order]"),
    ("empty order", robot("[robot.fetch_tool]\norder = []"), "[robot.fetch_tool.order]"),
    ("repeated order", robot('[robot.fetch_tool]\norder = ["colour", "colour"]'), "[robot.fetch_tool.order]"),
    ("order not a list", robot('[robot.fetch_tool]\norder = "colour"'), "[robot.fetch_tool.order]"),
    ("table_assembly option", robot("[robot.table_assembly]\nspeed = 2"), "[robot.table_assembly.speed]"),
    ("negative participant seed", sub("seed = 1\n", "seed = -1\n"), "[participants[0].seed]"),
    ("negative study seed", sub("seed = 7", "seed = -7"), "[study.seed]"),
    ("study seed beyond 2**32", sub("seed = 7", f"seed = {MAX_SEED + 1}"), "[study.seed]"),
    ("a billion particles", sub("particles = 8", "particles = 1000000000"), "[study.particles]"),
    ("a billion episodes", sub("episodes_per_task = 1", "episodes_per_task = 1000000000"), "[study.episodes_per_task]"),
    ("episodes as 1e9", sub("episodes_per_task = 1", "episodes_per_task = 1e9"), "[study.episodes_per_task]"),
    # a robot entry that is not a table
    ("robot entry is a number", robot("[robot]\nfetch_tool = 3"), "[robot.fetch_tool]"),
    ("robot is a number", lambda s: "robot = 3\n" + s, "[robot]"),
    # keys of the other participant kind, a folder as a key log
    ("keylogs on a scripted participant", sub('kind = "scripted"\nseed = 1', 'kind = "scripted"\nseed = 1\nkeylogs = { fetch_tool = "x.jsonl" }'),
     "[participants[0].keylogs]"),
    ("params on a keylog participant", sub('kind = "scripted"\nseed = 2', 'kind = "keylog"\nseed = 2'), "[participants[1].params]"),
    ("a folder as key log", keylog_s02("."), "[participants[1].keylogs.fetch_tool]"),
    ("key log for a task not studied", lambda s: keylog_s02(".")(s).replace('table_assembly = "." }', 'table_assembly = ".", false_belief = "." }'),
     "[participants[1].keylogs.false_belief]"),
    ("unknown kind", sub('kind = "scripted"\nseed = 1', 'kind = "robot"\nseed = 1'), "[participants[0].kind]"),
]


@pytest.mark.parametrize("case, edit, key", BAD, ids=[c[0] for c in BAD])
def test_bad_protocol_exits_2_naming_file_and_key_before_any_work(tmp_path, capsys, case, edit, key):
    bad = tmp_path / "bad.toml"
    bad.write_text(edit(SMOKE))
    out = tmp_path / "out"
    assert main(["run", str(bad), "--out", str(out), "--models", str(tmp_path / "no-models")]) == 2
    msg = one_sentence(capsys.readouterr().err, str(bad), key)
    assert msg.partition(key)[2].partition("; ")[2], msg  # "[key] problem; fix"
    assert not out.exists()


# (case, edit, check of the loaded protocol): the edges of every range are valid input
GOOD = [
    ("id with dot, dash and underscore", sub('id = "S01"', 'id = "P.01-a_b"'), lambda p: p.participants[0].id == "P.01-a_b"),
    ("64-character id", sub('id = "S01"', f'id = "{"S" * 64}"'), lambda p: p.participants[0].id == "S" * 64),
    ("rates at 0 and 1", sub("error_rate = 0.2, coarse_rate = 0.3", "error_rate = 1, coarse_rate = 0.0"),
     lambda p: p.participants[1].params == {"error_rate": 1.0, "coarse_rate": 0.0}),
    ("an hour's rt_median", sub("coarse_rate = 0.3", "coarse_rate = 0.3, rt_median = 3600, rt_min = 0"),
     lambda p: p.participants[1].params["rt_median"] == 3600.0),
    ("seed 0 and the largest seed", sub("seed = 7", f"seed = {MAX_SEED}"), lambda p: p.seed == MAX_SEED),
    ("1024 particles", sub("particles = 8", "particles = 1024"), lambda p: p.particles == 1024),
    ("order of one query", robot('[robot.fetch_tool]\norder = ["which"]'),
     lambda p: p.robot["fetch_tool"] == {"order": ["which"]}),
    ("empty table_assembly options", robot("[robot.table_assembly]"), lambda p: p.robot["table_assembly"] == {}),
]


@pytest.mark.parametrize("case, edit, check", GOOD, ids=[c[0] for c in GOOD])
def test_valid_edge_values_load(tmp_path, case, edit, check):
    f = tmp_path / "edge.toml"
    f.write_text(edit(SMOKE))
    assert check(load_protocol(f))
