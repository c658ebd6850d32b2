"""Valid protocols load as written: the pilot design, seeds, generated participant groups and the
record setting (every malformed protocol: test_reliability_protocol.py)."""

from pathlib import Path

from protocol_env import GROUP, SMOKE, sub, write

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
    other = load_protocol(write(tmp_path, sub("seed = 7", "seed = 8")(SMOKE) + GROUP))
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
    text = sub('model_preset = "pilot"', 'model_preset = "pilot"\nrecord = "beliefs"')(SMOKE)
    assert load_protocol(write(tmp_path, text)).record == "beliefs"


def test_the_generated_1000_participant_protocol_validates():
    p = load_protocol(Path("protocols/simulated_1000.toml"))
    assert len(p.participants) == len({s.id for s in p.participants}) == 1000
    assert p.record == "beliefs" and all(0 <= s.params["error_rate"] <= 0.2 for s in p.participants)
