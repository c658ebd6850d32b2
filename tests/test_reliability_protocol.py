"""Protocol files: every bad value is refused before any work, with exit 2 and one sentence that
names the file, the key and the fix (docs/RELIABILITY.md, "Input kinds"); valid edge values still
load. This is the one table of protocol errors: the study's keys, the participants and their
groups, the robot's options and the query designs."""

from __future__ import annotations

import pytest
from protocol_env import GROUP, ROOT, SMOKE, sub, write
from reliability_env import one_sentence

from study.cli import main
from study.session.protocol.load import MAX_SEED, load_protocol

PARTICIPANTS = "[[participants]]\nid = \"S01\""


def robot(table: str):
    """An edit adding a robot section before the participants."""
    return lambda s: s.replace(PARTICIPANTS, f"{table}\n\n{PARTICIPANTS}", 1)


S02_KEYLOG = 'kind = "keylog"\nseed = 2\nkeylogs = { fetch_tool = "LOG", table_assembly = "LOG" }'


def keylog_s02(log: str):
    def edit(s: str) -> str:
        s = sub("params = { error_rate = 0.2, coarse_rate = 0.3 }", "")(s)
        return sub('kind = "scripted"\nseed = 2', S02_KEYLOG.replace("LOG", log))(s)
    return edit


def group(edit=lambda g: g):
    """An edit appending the [[participant_groups]] table (protocol_env.GROUP), itself edited by `edit`."""
    return lambda s: s + edit(GROUP)


# a query design (conditions of robot policies) of two tasks, one scripted participant
DESIGN = """[study]
id = "t"
tasks = ["fetch_tool", "table_assembly"]
methods = ["leapt_transformer", "leapt_gru"]
episodes_per_task = 1
"""
PEOPLE = '\n[[participants]]\nid = "A"\nkind = "scripted"\nseed = 1\n'
CONDS = '\n[[robot.conditions]]\nid = "s"\npolicy = "scripted"\n\n[[robot.conditions]]\nid = "b"\npolicy = "information_gain"\n'
P11_LOG = ROOT / "participants" / "logs" / "P11_fetch_tool.jsonl"
KEYLOG_PERSON = (f'\n[[participants]]\nid = "K"\nkind = "keylog"\nseed = 2\n'
                 f'keylogs = {{ fetch_tool = "{P11_LOG}", table_assembly = "{P11_LOG}" }}\n')



def design(extra: str, people: str = PEOPLE):
    """A whole query-design protocol (the smoke protocol is not read) with `extra` tables."""
    return lambda s: DESIGN + extra + people


# (case, edit of protocols/smoke.toml (None: no file at all), what the message names right after
# the file, and the problem it states there)
BAD = [
    ("no such file", lambda s: None, "cannot read the protocol", ""),
    ("not TOML", sub("[study]", "[study\n"), "not valid TOML", ""),
    # a study id that is a path, an unknown key, a value out of range or of the wrong type
    ("study id ..", sub('id = "smoke"', 'id = ".."'), "[study.id]", ""),
    ("study id .", sub('id = "smoke"', 'id = "."'), "[study.id]", ""),
    ("study id with slash", sub('id = "smoke"', 'id = "a/b"'), "[study.id]", ""),
    ("unknown study key", sub("seed = 7", "seed = 7\nbogus = 1"), "[study.bogus]", "is not a known key"),
    ("zero episodes", sub("episodes_per_task = 1", "episodes_per_task = 0"), "[study.episodes_per_task]", "must be > 0"),
    ("episodes as text", sub("episodes_per_task = 1", 'episodes_per_task = "one"'), "[study.episodes_per_task]",
     "must be int"),
    ("unknown task", sub('"fetch_tool", "table_assembly"]', '"fetch_tool", "juggling"]'), "[study.tasks]",
     "unknown task 'juggling'"),
    ("unknown method", sub('"baseline_d"]', '"baseline_x"]'), "[study.methods]", "unknown method 'baseline_x'"),
    ("negative particles", sub("particles = 8", "particles = -1"), "[study.particles]", "must be > 0"),
    ("unknown preset", sub('model_preset = "pilot"', 'model_preset = "huge"'), "[study.model_preset]",
     "unknown preset 'huge'"),
    ("unknown record mode", sub('model_preset = "pilot"', 'model_preset = "pilot"\nrecord = "images"'), "[study.record]",
     "unknown mode 'images'"),
    # participant ids that are paths, empty, hidden, hold NUL or repeat another
    ("id escapes --out", sub('id = "S01"', 'id = "../../etc/x"'), "[participants[0].id]", ""),
    ("id with slash", sub('id = "S01"', 'id = "a/b"'), "[participants[0].id]", ""),
    ("empty id", sub('id = "S01"', 'id = ""'), "[participants[0].id]", ""),
    ("hidden-file id", sub('id = "S01"', 'id = ".S01"'), "[participants[0].id]", ""),
    ("NUL in id", sub('id = "S01"', 'id = "S\\u00001"'), "[participants[0].id]", ""),
    ("id with space", sub('id = "S01"', 'id = "S 01"'), "[participants[0].id]", ""),
    ("id of 65 characters", sub('id = "S01"', f'id = "{"S" * 65}"'), "[participants[0].id]", ""),
    ("duplicate id", sub('id = "S02"', 'id = "S01"'), "[participants[1].id]", "duplicate participant id 'S01'"),
    # values that used to fail only after training
    ("error rate 1.5", sub("error_rate = 0.2", "error_rate = 1.5"), "[participants[1].params.error_rate]", ""),
    ("NaN error rate", sub("error_rate = 0.2", "error_rate = nan"), "[participants[1].params.error_rate]", ""),
    ("error rate as text", sub("error_rate = 0.2", 'error_rate = "often"'), "[participants[1].params.error_rate]",
     "must be a number"),
    ("negative rt_min", sub("coarse_rate = 0.3", "coarse_rate = 0.3, rt_min = -1"), "[participants[1].params.rt_min]", ""),
    ("zero rt_median", sub("coarse_rate = 0.3", "coarse_rate = 0.3, rt_median = 0"), "[participants[1].params.rt_median]",
     ""),
    ("infinite rt_median", sub("coarse_rate = 0.3", "coarse_rate = 0.3, rt_median = inf"),
     "[participants[1].params.rt_median]", ""),
    ("huge rt_sigma", sub("coarse_rate = 0.3", "coarse_rate = 0.3, rt_sigma = 1e9"), "[participants[1].params.rt_sigma]",
     ""),
    ("bool param", sub("error_rate = 0.2", "error_rate = true"), "[participants[1].params.error_rate]", ""),
    ("unknown robot option", robot("[robot.fetch_tool]\ncolour_first = true"), "[robot.fetch_tool.colour_first]", ""),
    ("unknown query in order", robot('[robot.fetch_tool]\norder = ["size"]'), "[robot.fetch_tool.order]", ""),
    ("empty order", robot("[robot.fetch_tool]\norder = []"), "[robot.fetch_tool.order]", ""),
    ("repeated order", robot('[robot.fetch_tool]\norder = ["colour", "colour"]'), "[robot.fetch_tool.order]", ""),
    ("order not a list", robot('[robot.fetch_tool]\norder = "colour"'), "[robot.fetch_tool.order]", ""),
    ("table_assembly option", robot("[robot.table_assembly]\nspeed = 2"), "[robot.table_assembly.speed]", ""),
    ("negative participant seed", sub("seed = 1\n", "seed = -1\n"), "[participants[0].seed]", ""),
    ("negative study seed", sub("seed = 7", "seed = -7"), "[study.seed]", ""),
    ("study seed beyond 2**32", sub("seed = 7", f"seed = {MAX_SEED + 1}"), "[study.seed]", ""),
    ("a billion particles", sub("particles = 8", "particles = 1000000000"), "[study.particles]", ""),
    ("a billion episodes", sub("episodes_per_task = 1", "episodes_per_task = 1000000000"), "[study.episodes_per_task]",
     ""),
    ("episodes as 1e9", sub("episodes_per_task = 1", "episodes_per_task = 1e9"), "[study.episodes_per_task]", ""),
    # a robot entry that is not a table
    ("robot entry is a number", robot("[robot]\nfetch_tool = 3"), "[robot.fetch_tool]", ""),
    ("robot is a number", lambda s: "robot = 3\n" + s, "[robot]", ""),
    # keys of the other participant kind, key logs that are missing or folders
    ("keylogs on a scripted participant", sub('kind = "scripted"\nseed = 1', 'kind = "scripted"\nseed = 1\nkeylogs = { fetch_tool = "x.jsonl" }'),
     "[participants[0].keylogs]", ""),
    ("params on a keylog participant", sub('kind = "scripted"\nseed = 2', 'kind = "keylog"\nseed = 2'), "[participants[1].params]",
     ""),
    ("a missing key log", keylog_s02("nope.jsonl"), "[participants[1].keylogs.fetch_tool]",
     "key log 'nope.jsonl' does not exist"),
    ("a folder as key log", keylog_s02("."), "[participants[1].keylogs.fetch_tool]", ""),
    ("key log for a task not studied", lambda s: keylog_s02(".")(s).replace('table_assembly = "." }', 'table_assembly = ".", false_belief = "." }'),
     "[participants[1].keylogs.false_belief]", ""),
    ("unknown kind", sub('kind = "scripted"\nseed = 1', 'kind = "robot"\nseed = 1'), "[participants[0].kind]", ""),
    # [[participant_groups]], each broken one way
    ("group of none", group(sub("count = 250", "count = 0")), "[participant_groups[0].count]", "must be"),
    ("group id prefix a path", group(sub('id_prefix = "Q"', 'id_prefix = "../x"')), "[participant_groups[0].id_prefix]",
     "'../x' does not start a usable id"),
    ("two groups of one prefix", group(lambda g: g + g), "[participant_groups[1].id_prefix]",
     "generates the id 'Q0001', which another participant has"),
    ("uniform low above high", group(sub("[0.0, 0.2]", "[0.3, 0.2]")),
     "[participant_groups[0].distributions.error_rate.uniform]", "low 0.3 is above high 0.2"),
    ("group error rate beyond 1", group(sub("[0.0, 0.2]", "[0.0, 1.5]")), "[participant_groups[0].distributions.error_rate]",
     "must be a finite number within [0, 1]"),
    ("unknown distribution", group(sub("uniform = [0.0, 0.2]", "beta = [1, 2]")),
     "[participant_groups[0].distributions.error_rate]", "must be one of"),
    ("unknown distributed parameter", group(sub("rt_sigma =", "colour =")), "[participant_groups[0].distributions.colour]",
     "is not a known key"),
    ("a parameter fixed and distributed", group(sub("{ coarse_rate = 0.1 }", "{ error_rate = 0.1 }")),
     "[participant_groups[0].distributions.error_rate]", "is also fixed in params"),
    ("a group of key-log participants", group(sub("count = 250", 'count = 2\nkind = "keylog"')),
     "[participant_groups[0].kind]", "a group generates scripted participants"),
    ("group seed base beyond 2**32", group(sub("seed_base = 10000", "seed_base = 4294967290")),
     "[participant_groups[0].seed_base]", "must be"),
    # query designs: the policies, their options, the conditions and the human poses
    ("unknown policy", design('[robot.fetch_tool]\npolicy = "greedy"\n'), "[robot.fetch_tool.policy]", ""),
    ("negative query cost", design('[robot.fetch_tool]\npolicy = "information_gain"\nquery_cost = -1\n'),
     "[robot.fetch_tool.query_cost]", ""),
    ("query cost as text", design('[robot.fetch_tool]\npolicy = "information_gain"\nquery_cost = "a lot"\n'),
     "[robot.fetch_tool.query_cost]", ""),
    ("belief of a method not studied", design('[robot.table_assembly]\npolicy = "information_gain"\nbelief = "baseline_s"\n'),
     "[robot.table_assembly.belief]", ""),
    ("belief of no method", design('[robot.fetch_tool]\npolicy = "information_gain"\nbelief = "oracle"\n'),
     "[robot.fetch_tool.belief]", ""),
    ("query cost of the scripted policy", design("[robot.table_assembly]\nquery_cost = 0.2\n"),
     "[robot.table_assembly.query_cost]", ""),
    ("order of an information-gain policy", design('[robot.fetch_tool]\npolicy = "information_gain"\norder = ["colour"]\n'),
     "[robot.fetch_tool.order]", ""),
    ("one condition", design('[robot]\nconditions = [{ id = "s", policy = "scripted" }]\n'), "[robot.conditions]", ""),
    ("a task policy beside conditions", design('[robot.fetch_tool]\npolicy = "scripted"\n' + CONDS),
     "[robot.fetch_tool.policy]", ""),
    ("two conditions of one id", design(CONDS.replace('id = "b"', 'id = "s"')), "[robot.conditions[1].id]", ""),
    ("unknown condition key", design(CONDS + 'colour = "red"\n'), "[robot.conditions[1].colour]", ""),
    ("unknown human pose", design('[human_poses]\nfetch_tool = ["standing"]\n'), "[human_poses.fetch_tool]", ""),
    ("poses of a task not studied", design('[human_poses]\nfalse_belief = ["front"]\n'), "[human_poses.false_belief]", ""),
    ("key logs in a query design", design('[human_poses]\nfetch_tool = ["far"]\n', PEOPLE + KEYLOG_PERSON),
     "[participants]", "key-log participants (K)"),
]


@pytest.mark.parametrize("case, edit, key, problem", BAD, ids=[c[0] for c in BAD])
def test_bad_protocol_exits_2_naming_file_key_and_fix_before_any_work(tmp_path, capsys, case, edit, key, problem):
    text = edit(SMOKE)
    bad = tmp_path / "bad.toml" if text is None else write(tmp_path, text)
    out = tmp_path / "out"
    assert main(["run", str(bad), "--out", str(out), "--models", str(tmp_path / "no-models")]) == 2
    msg = one_sentence(capsys.readouterr().err, f"{bad}: {key}")
    said = msg.partition(f"{bad}: {key}")[2]
    assert problem in said.partition("; ")[0] and said.partition("; ")[2], msg  # "FILE: [key] problem; fix"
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
    assert check(load_protocol(write(tmp_path, edit(SMOKE), "edge.toml")))
