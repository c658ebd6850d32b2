"""Protocols are validated up front: each malformed file gets one clear error naming file and key."""

from pathlib import Path

import pytest

from study.errors import UserError
from study.protocol import load_protocol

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
