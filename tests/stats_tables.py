"""Tidy tables for the statistics tests (n subjects x k conditions with a known condition effect),
and the two ways the tests analyse one: in process (:func:`analyze_tidy`, :func:`refuses`) and by
the command (:func:`stats_args`, :func:`finite_json`)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

SRC = "results.csv"  #: the source a table analysed in process names in its messages


def tidy(y: np.ndarray, conditions: Sequence[str] | None = None) -> pd.DataFrame:
    """A tidy table from an n x k matrix (columns subject, cond, y; subjects s0.., conditions A, B,
    C, ... unless `conditions` names them)."""
    n, k = y.shape
    names = [chr(65 + j) for j in range(k)] if conditions is None else list(conditions)
    assert len(names) == k, (names, k)
    return pd.DataFrame({
        "subject": np.repeat([f"s{i}" for i in range(n)], k),
        "cond": np.tile(names, n),
        "y": y.ravel(),
    })


def scores(n: int = 6, k: int = 3, seed: int = 0, scale: float = 1.0) -> np.ndarray:
    """An n x k matrix of normal noise plus the condition's index (a clear effect), times `scale`."""
    rng = np.random.default_rng(seed)
    return (rng.normal(size=(n, k)) + np.arange(k)) * scale


def analyze_tidy(df: pd.DataFrame, source: str | None = SRC, **kw: Any):
    """`study.analysis.stats.analyze` of a :func:`tidy` table's columns."""
    from study.analysis.stats import analyze

    return analyze(df, "y", "cond", "subject", source=source, **kw)


def refuses(df: pd.DataFrame, *words: str, **kw: Any) -> str:
    """The message of the UserError that :func:`analyze_tidy` raises on `df`; it names the source
    and every one of `words`."""
    from study.errors import UserError

    with pytest.raises(UserError) as err:
        analyze_tidy(df, **kw)
    msg = str(err.value)
    assert SRC in msg, msg
    for w in words:
        assert w in msg, msg
    return msg


def stats_args(path: str | Path, *extra: str) -> list[str]:
    """The `leapt-study stats` arguments that analyse a :func:`tidy` table written to `path`."""
    return ["stats", str(path), "--dv", "y", "--within", "cond", "--subject", "subject", *extra]


def finite_json(text: str) -> dict:
    """The JSON that `stats --json` printed; fails on NaN or an infinity in it."""
    def refuse(name: str):
        raise AssertionError(f"{name} in the JSON output")
    return json.loads(text, parse_constant=refuse)
