"""Protocols are validated up front: each malformed file gets one clear error naming file and key."""

from pathlib import Path

import pytest

from study.errors import UserError
from study.session.protocol.load import load_protocol

PILOT = Path("protocols/pilot.toml")


def test_pilot_protocol_is_the_papers_design():
    p = load_protocol(PILOT)
    assert p.study == "pilot" and len(p.participants) == 12
    assert p.tasks == ("fetch_tool", "table_assembly") and len(p.methods) == 4
    assert {s.kind for s in p.participants} == {"scripted", "keylog"}
    orders = [tuple(p.task_order(i)) for i in range(12)]
    assert orders.count(("fetch_tool", "table_assembly")) == orders.count(("table_assembly", "fetch_tool")) == 6


def test_episode_seeds_follow_the_keylog_convention():
    p = load_protocol(PILOT)
    p11 = next(s for s in p.participants if s.id == "P11")
    assert p.episode_seeds(p11) == [11000, 11001, 11002, 11003]


SMOKE = Path("protocols/smoke.toml").read_text()


GROUP = """
[[participant_groups]]
count = 250
id_prefix = "Q"
seed_base = 10000
params = { coarse_rate = 0.1 }
distributions = { error_rate = { uniform = [0.0, 0.2] }, rt_median = { normal = [1.5, 0.5] }, rt_sigma = { choice = [0.2, 0.4] } }
"""

# [[participant_groups]] tables appended to the smoke protocol, each broken one way
GROUP_CASES = [
    (lambda g: g.replace("count = 250", "count = 0"), r"count\] must be"),
    (lambda g: g.replace('id_prefix = "Q"', 'id_prefix = "../x"'), r"id_prefix\] '../x' does not start a usable id"),
    (lambda g: g + g, r"participant_groups\[1\]\.id_prefix\] generates the id 'Q0001', which another participant has"),
    (lambda g: g.replace("[0.0, 0.2]", "[0.3, 0.2]"), r"low 0.3 is above high 0.2"),
    (lambda g: g.replace("[0.0, 0.2]", "[0.0, 1.5]"), r"error_rate\] must be a finite number within \[0, 1\]"),
    (lambda g: g.replace("uniform = [0.0, 0.2]", "beta = [1, 2]"), r"error_rate\] must be one of"),
    (lambda g: g.replace("rt_sigma =", "colour ="), r"distributions\.colour\] is not a known key"),
    (lambda g: g.replace("{ coarse_rate = 0.1 }", "{ error_rate = 0.1 }"), r"error_rate\] is also fixed in params"),
    (lambda g: g.replace("count = 250", 'count = 2\nkind = "keylog"'), r"kind\] a group generates scripted participants"),
    (lambda g: g.replace("seed_base = 10000", "seed_base = 4294967290"), r"seed_base\] must be"),
]


def write(tmp_path, text):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    return f


@pytest.mark.parametrize(
    "edit, key",
    [
        (lambda s: s.replace("seed = 7", "seed = 7\ncolour = 3"), r"\[study\.colour\] is not a known key"),
        (lambda s: s.replace("episodes_per_task = 1", 'episodes_per_task = "one"'), r"\[study\.episodes_per_task\] must be int"),
        (lambda s: s.replace("episodes_per_task = 1", "episodes_per_task = 0"), r"\[study\.episodes_per_task\] must be > 0"),
        (lambda s: s.replace('"fetch_tool", "table_assembly"]', '"fetch_tool", "juggling"]'), r"unknown task 'juggling'"),
        (lambda s: s.replace('"baseline_d"]', '"baseline_x"]'), r"unknown method 'baseline_x'"),
        (lambda s: s.replace('id = "S02"', 'id = "S01"'), r"duplicate participant id 'S01'"),
        (lambda s: s.replace('kind = "scripted"\nseed = 2', 'kind = "keylog"\nseed = 2\nkeylogs = { fetch_tool = "nope.jsonl", table_assembly = "nope.jsonl" }').replace("params = { error_rate = 0.2, coarse_rate = 0.3 }", ""),
         r"key log 'nope.jsonl' does not exist"),
        (lambda s: s.replace("particles = 8", "particles = -1"), r"\[study\.particles\] must be > 0"),
        (lambda s: s.replace("[study]", "[study\n"), r"not valid TOML"),
        (lambda s: s.replace('model_preset = "pilot"', 'model_preset = "huge"'), r"unknown preset 'huge'"),
        (lambda s: s.replace("error_rate = 0.2", 'error_rate = "often"'), r"params\.error_rate\] must be a number"),
        *((lambda s, e=e: s + e(GROUP), key) for e, key in GROUP_CASES),
    ],
)
def test_malformed_protocols_name_file_and_key(tmp_path, edit, key):
    f = write(tmp_path, edit(SMOKE))
    with pytest.raises(UserError, match=key) as err:
        load_protocol(f)
    assert str(f) in str(err.value)


def test_unreadable_file(tmp_path):
    with pytest.raises(UserError, match="cannot read the protocol"):
        load_protocol(tmp_path / "missing.toml")




def test_participant_groups_generate_seeded_scripted_participants(tmp_path):
    p = load_protocol(write(tmp_path, SMOKE + GROUP))
    people = p.participants
    assert [s.id for s in people[:3]] == ["S01", "S02", "Q0001"] and people[-1].id == "Q0250"
    group = people[2:]
    assert len(group) == 250 and [s.seed for s in group] == list(range(10001, 10251))
    errors = [s.params["error_rate"] for s in group]
    assert all(0.0 <= e <= 0.2 for e in errors) and len(set(errors)) > 200  # drawn, not one value
    assert 0.08 < sum(errors) / len(errors) < 0.12  # uniform [0, 0.2] has mean 0.1
    assert {s.params["rt_sigma"] for s in group} == {0.2, 0.4}
    assert all(s.params["coarse_rate"] == 0.1 and s.params["rt_median"] > 0 for s in group)
    again = load_protocol(write(tmp_path, SMOKE + GROUP))
    assert again.participants == people  # the same protocol gives the same people
    other = load_protocol(write(tmp_path, SMOKE.replace("seed = 7", "seed = 8", 1) + GROUP))
    assert [s.params for s in other.participants[2:]] != [s.params for s in group]  # seeded by the study seed
    # counterbalancing runs over the generated participants as over listed ones
    orders = {tuple(p.task_order(i)) for i in range(len(people))}
    assert orders == {("fetch_tool", "table_assembly"), ("table_assembly", "fetch_tool")}


def test_a_protocol_may_list_only_groups(tmp_path):
    head = SMOKE.split("[[participants]]")[0]
    p = load_protocol(write(tmp_path, head + GROUP.replace("count = 250", "count = 3")))
    assert [s.id for s in p.participants] == ["Q0001", "Q0002", "Q0003"]


def test_record_setting(tmp_path):
    assert load_protocol(write(tmp_path, SMOKE)).record == "full"
    text = SMOKE.replace('model_preset = "pilot"', 'model_preset = "pilot"\nrecord = "beliefs"')
    assert load_protocol(write(tmp_path, text)).record == "beliefs"
    with pytest.raises(UserError, match=r"\[study\.record\] unknown mode 'images'"):
        load_protocol(write(tmp_path, text.replace('"beliefs"', '"images"')))


def test_the_generated_1000_participant_protocol_validates():
    p = load_protocol(Path("protocols/simulated_1000.toml"))
    assert len(p.participants) == len({s.id for s in p.participants}) == 1000
    assert p.record == "beliefs" and all(0 <= s.params["error_rate"] <= 0.2 for s in p.participants)
