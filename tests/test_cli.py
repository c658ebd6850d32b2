"""The `leapt-study` entry point: every command has --help, and a command imports only itself."""

from __future__ import annotations

import subprocess
import sys

import pytest

from study.cli import command_names, main

HEAVY = ("statsmodels", "matplotlib", "rerun")  # what the report and the recordings pull in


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


def test_parsing_a_command_does_not_import_the_others():
    """Parsing one command imports that command's module alone, not the statistics, plotting or
    recording libraries of the others (about 3 s at every start-up: bench/cli_startup.py)."""
    code = ("import sys\nfrom study.cli import main\n"
            "try:\n    main(['run', '--help'])\nexcept SystemExit:\n    pass\n"
            f"print([m for m in {HEAVY!r} if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == "[]", out

