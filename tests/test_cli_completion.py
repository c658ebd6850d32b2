"""`leapt-study completion bash|zsh`: the scripts are valid shell and complete the sub-commands,
their actions and the choices of their options."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from study.cli import command_names, main
from study.commands.completion import script
from study.registry import TASK_NAMES

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def bash_script(tmp_path_factory):
    path = tmp_path_factory.mktemp("completion") / "leapt-study.bash"
    path.write_text(script("bash"))
    return path


def complete(bash_script, *words: str) -> list[str]:
    """What bash offers for the last of `words` (the command line up to the cursor), through the
    function the script registers with `complete -F`."""
    func = re.search(r"^complete .*-F (\S+) leapt-study$", bash_script.read_text(), re.M).group(1)
    line = " ".join(("leapt-study", *words))
    call = (f"source {bash_script}\nCOMP_WORDS=(leapt-study {' '.join(repr(w) for w in words)})\n"
            f"COMP_CWORD={len(words)}\nCOMP_LINE={line!r}\nCOMP_POINT={len(line)}\n{func}\n"
            'printf "%s\\n" "${COMPREPLY[@]}"\n')
    out = subprocess.run(["bash", "-c", call], capture_output=True, text=True, check=True, cwd=ROOT).stdout
    return sorted(filter(None, out.splitlines()))


def test_the_bash_script_is_valid_bash(bash_script):
    subprocess.run(["bash", "-n", str(bash_script)], check=True)


def test_bash_completes_the_sub_commands(bash_script):
    assert complete(bash_script, "") == sorted(command_names())
    assert complete(bash_script, "st") == ["stats"]


def test_bash_completes_actions_options_and_choices(bash_script):
    assert complete(bash_script, "models", "") == ["export", "verify"]
    assert complete(bash_script, "tasks", "preview", "--task", "") == sorted([*TASK_NAMES, "all"])
    assert "--jobs" in complete(bash_script, "run", "--")
    assert complete(bash_script, "completion", "") == ["bash", "zsh"]
    assert "--version" in complete(bash_script, "--")
    assert complete(bash_script, "run", "protocols/smo") == ["protocols/smoke.toml"]  # paths: file names
    assert complete(bash_script, "run", "--seed", "") == []  # a number: nothing to offer


def test_the_zsh_script_is_a_compdef_of_every_command(tmp_path):
    text = script("zsh")
    assert text.startswith("#compdef leapt-study") and all(f"{name}:" in text for name in command_names())
    if not shutil.which("zsh"):
        return  # the text checks above only
    path = tmp_path / "_leapt-study"
    path.write_text(text)
    subprocess.run(["zsh", "-n", str(path)], check=True)
    # as ~/.zshrc loads it: after compinit, `eval "$(leapt-study completion zsh)"` registers the function
    # shtab >= 1.14 registers from a precmd hook (before the next prompt): run the hooks as a prompt would
    load = (f"autoload -U compinit && compinit -u -d {tmp_path / 'zcompdump'}\n"
            f'eval "$(<{path})"\nfor hook in $precmd_functions; do $hook; done\n'
            'print -- "${_comps[leapt-study]}"')
    done = subprocess.run(["zsh", "-f", "-c", load], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == re.search(r"compdef (\S+) -N leapt-study", text).group(1), done.stderr


def test_the_command_prints_the_script(capsys):
    assert main(["completion", "bash"]) == 0
    assert capsys.readouterr().out.rstrip("\n") == script("bash").rstrip("\n")
