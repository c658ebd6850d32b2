"""Install packages into the running virtual environment the way pip would, only faster.

    .venv/bin/python tools/install.py -e '.[test]'

The Makefile's installs go through here. It installs uv (a pinned release) into the environment
and has it install the arguments with the indexes, find-links and constraints of pip's own
configuration (`pip config list`: files and PIP_* variables) and pip's choice among them
(`--index-strategy unsafe-best-match`: the newest release on any index, as pip picks), so the
environment holds the same versions pip would give. Wheels are not byte-compiled up front
(Python compiles what it imports). On a fresh clone here this took 22 s where
`pip install --no-compile -e .` took 74 s.

Where uv cannot be installed or fails (no registry, a platform without a uv wheel), it falls
back to `pip install --no-compile` with the same arguments and says so.
"""

from __future__ import annotations

import os
import shlex
import subprocess
import sys

UV = "uv==0.13.15"  #: the release verified here
#: pip settings that decide where packages come from, and the uv option for each
PIP_TO_UV = {"index-url": "--index-url", "extra-index-url": "--extra-index-url",
             "find-links": "--find-links", "constraint": "--constraint"}


def pip_config() -> list[tuple[str, str]]:
    """(setting, value) pairs of pip's configuration, e.g. ("find-links", "/opt/wheels")."""
    out = subprocess.run([sys.executable, "-m", "pip", "config", "list"], capture_output=True, text=True, check=False).stdout
    pairs = []
    for line in out.splitlines():
        key, _, value = line.partition("=")
        pairs.append((key.rsplit(".", 1)[-1], value.strip().strip("'\"")))
    return pairs


def pip_settings(config: list[tuple[str, str]]) -> list[str]:
    """uv options for the index, find-links and constraint settings in pip's configuration."""
    # a setting pip reads from a file and from PIP_* appears twice: pass it once
    pairs = dict.fromkeys((PIP_TO_UV[name], item) for name, value in config if name in PIP_TO_UV
                          for item in shlex.split(value))
    return [part for pair in pairs for part in pair]


def run(cmd: list[str], env: dict[str, str] | None = None) -> bool:
    """Run a command; whether it succeeded."""
    return subprocess.run(cmd, check=False, env=env).returncode == 0


def main(args: list[str]) -> int:
    py = sys.executable
    if run([py, "-m", "pip", "install", "--quiet", UV]):
        config = pip_config()
        env = dict(os.environ)
        for name, value in config:  # pip's certificate bundle for uv too (a registry behind a proxy)
            if name == "cert" and value:
                env.setdefault("SSL_CERT_FILE", value)
        uv = [py, "-m", "uv", "pip", "install", "--quiet", "--python", py,
              "--index-strategy", "unsafe-best-match", *pip_settings(config), *args]
        if run(uv, env):
            return 0
        print("tools/install.py: uv failed; installing with pip instead", file=sys.stderr)
    else:
        print("tools/install.py: could not install uv; installing with pip instead", file=sys.stderr)
    return 0 if run([py, "-m", "pip", "install", "--quiet", "--no-compile", *args]) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
