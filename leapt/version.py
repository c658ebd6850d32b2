"""The code version: ``leapt.__version__`` plus the git commit when known. Imports nothing heavy
(`leapt-study --version` prints it at once; `leapt.train` records it in every checkpoint)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import leapt


def code_version() -> str:
    """``leapt.__version__`` plus the git commit when known (informational; only the version is checked)."""
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=5, cwd=Path(__file__).parent)
        sha = rev.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        sha = ""
    return f"{leapt.__version__}+g{sha}" if sha else leapt.__version__
