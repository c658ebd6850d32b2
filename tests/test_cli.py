"""The `leapt-study` entry point: every command has --help, a command imports only itself,
`--version`, what Ctrl-C says when a command says nothing itself, and the tables of `tasks list`
and `models verify`."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import pytest

import study
from leapt.version import code_version
from study import cli
from study.cli import build_parser, command_names, main
from study.errors import UserError

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("torch", "scipy", "rerun", "mujoco", "pandas", "statsmodels", "matplotlib", "cv2")


@pytest.mark.parametrize("name", command_names())
def test_every_command_has_help(name, capsys):
    with pytest.raises(SystemExit) as exit_:
        main([name, "--help"])
    assert exit_.value.code == 0
    assert f"leapt-study {name}" in capsys.readouterr().out


def test_an_unknown_command_lists_every_command(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["rnu"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "invalid choice" in err and all(name in err for name in command_names())


def test_no_command_prints_the_list_and_fails(capsys):
    assert main([]) == 2
    out = capsys.readouterr().out
    assert all(name in out for name in command_names())


def test_no_help_imports_a_heavy_library():
    """`--help` of the CLI and of every command (and its actions) builds its parser without torch,
    SciPy, pandas, statsmodels, MuJoCo, Rerun, matplotlib or OpenCV (seconds at every start-up:
    bench/cli_startup.py); one fresh interpreter asks them all."""
    helps = [["--help"], *([name, "--help"] for name in command_names()),
             ["models", "export", "--help"], ["models", "verify", "--help"], ["tasks", "preview", "--help"],
             ["classifiers", "train", "--help"], ["--version"]]
    code = ("import sys\nfrom study.cli import main\n"
            f"for argv in {helps!r}:\n    try:\n        main(argv)\n    except SystemExit:\n        pass\n"
            f"print([m for m in {HEAVY!r} if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == "[]", out


def test_version_names_the_package_and_the_code_version(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    assert out == f"leapt-study {study.__version__} (code version {code_version()})\n"
    assert code_version().startswith(study.__version__)


def test_the_padjust_choices_are_the_analysis_methods():
    from study.analysis.posthoc import PADJUST_METHODS
    from study.commands import PADJUST_CHOICES

    assert tuple(PADJUST_CHOICES) == tuple(PADJUST_METHODS)


# ---- Ctrl-C ------------------------------------------------------------------------------------
def test_ctrl_c_while_the_parser_is_built_says_nothing_was_written(monkeypatch, capsys):
    def interrupted(only=None):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "build_parser", interrupted)
    assert main(["run", "protocols/smoke.toml"]) == 130
    assert capsys.readouterr().err == f"leapt-study run: {cli.STARTUP_INTERRUPT}\n"


def test_ctrl_c_in_a_command_that_says_nothing_itself_still_says_what_was_kept(monkeypatch, capsys):
    import study.commands.tasks as tasks

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(tasks, "run_list", interrupted)
    assert main(["tasks", "list"]) == 130
    assert capsys.readouterr().err == f"leapt-study tasks: {cli.WORK_INTERRUPT}\n"


def test_ctrl_c_in_train_names_the_checkpoints_and_how_to_resume():
    from study.commands.train import interrupted

    said = interrupted(argparse.Namespace(out=None, task="fetch_tool", no_resume=True))
    assert "checkpoints/fetch_tool" in said and "without --no-resume" in said and "resume" in said
    assert "without" not in interrupted(argparse.Namespace(out="ck", task="fetch_tool", no_resume=False))


# ---- tables ------------------------------------------------------------------------------------
def test_tasks_list_is_an_aligned_table(capsys):
    from study.tasks import TASK_NAMES, task_class

    assert main(["tasks", "list"]) == 0
    out = capsys.readouterr().out
    table = out.split("\n\n")[0].splitlines()
    assert table[0].split()[:3] == ["task", "name", "T"] and "robot actions" in table[0]
    assert [line.split()[0] for line in table[1:]] == list(TASK_NAMES)
    assert len({len(line) for line in table}) == 1, table  # the last column is right-aligned: one width
    for name in TASK_NAMES:  # every vocabulary in full, and no Python list or quotes anywhere
        assert f"\n{name}\n" in out and ", ".join(task_class(name).vocab.queries) in out
    assert not set("[]'") & set(out)


def test_models_verify_prints_column_headers(capsys):
    """The real check of one task's shipped models: a header naming every column, the rows under it."""
    from study.commands.models import VERIFY_COLUMNS, verify_row

    assert main(["models", "verify", "--task", "false_belief"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == verify_row(*(h for h, _ in VERIFY_COLUMNS))
    assert lines[0].split("  ")[0] == "task" and "held-out figure" in lines[0] and lines[0].endswith("check")
    rows = [line for line in lines[1:] if line.endswith(("  ok", "  OFF", "  LOW"))]
    assert len(rows) >= 7 and all(line.startswith(("false_belief", " ")) for line in rows)
    sidecar_end = lines[0].index("sidecar") + len("sidecar")  # numbers right-aligned under their header
    assert all(line[sidecar_end - 1] != " " for line in rows)


def test_run_names_the_report_once(tmp_path, monkeypatch, capsys):
    """The session prints where its report went; the command adds the recordings and the viewer
    command, not a second `report:` line."""
    from study.session import runner

    def session(protocol, out, **kwargs):
        print(f"report: {out}/report.md and {out}/report.html")
        return out

    monkeypatch.setattr(runner, "run_study", session)
    assert main(["run", str(ROOT / "protocols" / "smoke.toml"), "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert out.count("report:") == 1 and f"recordings: {tmp_path}/" in out and "leapt-study view" in out


def test_record_keeps_its_key_log_under_recordings_by_default(tmp_path, monkeypatch):
    """`record --web ...` without --out: the key log goes to recordings/<participant>_<task>.jsonl
    (results and view beside it), and an existing one is never overwritten without --force."""
    from study.commands.record import check_args

    monkeypatch.chdir(tmp_path)
    (tmp_path / "recordings").mkdir()
    args = build_parser().parse_args(["record", "--web", "--task", "fetch_tool", "--participant", "P20"])
    log, rows, view = check_args(args)
    assert log == Path("recordings") / "P20_fetch_tool.jsonl" and rows.parent == view.parent == log.parent
    log.write_text("{}\n")
    with pytest.raises(UserError, match="exists"):
        check_args(build_parser().parse_args(["record", "--task", "fetch_tool", "--participant", "P20"]))
