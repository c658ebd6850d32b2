"""`leapt-study completion bash|zsh`: print a shell-completion script for every command and option.

The script is generated from the CLI's own parsers (shtab), so it completes the sub-commands, their
actions (`models export`, `tasks preview`, ...), options and choices such as `--task`, and file
names where a command takes a path. Load it from the shell's start-up file (README, "Commands"):

    eval "$(leapt-study completion bash)"    # in ~/.bashrc
    eval "$(leapt-study completion zsh)"     # in ~/.zshrc, after `autoload -U compinit && compinit`
"""

from __future__ import annotations

import argparse
from pathlib import Path

SHELLS = ("bash", "zsh")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `completion` sub-command."""
    p = sub.add_parser("completion", help="print a bash or zsh completion script (for ~/.bashrc or ~/.zshrc)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("shell", choices=SHELLS, help="the shell to complete in")
    p.set_defaults(func=run)


def complete_paths(parser: argparse.ArgumentParser, files: dict[str, str]) -> None:
    """Mark every argument that takes a value but names no choices and no number (a protocol, a
    folder, a CSV, an --out ...) as a path, so that the shells complete file names there."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                complete_paths(sub, files)
        elif action.nargs != 0 and not action.choices and action.type in (None, str, Path):
            action.complete = files  # read by shtab


def script(shell: str) -> str:
    """The completion script of `leapt-study` for `shell`."""
    import shtab

    from study.cli import build_parser

    parser = build_parser()
    complete_paths(parser, shtab.FILE)
    return shtab.complete(parser, shell=shell)


def run(args: argparse.Namespace) -> int:
    print(script(args.shell))
    return 0
