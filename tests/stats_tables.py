"""Tidy tables for the statistics tests: n subjects x k conditions with a known condition effect."""

from __future__ import annotations

import numpy as np
import pandas as pd


def tidy(y: np.ndarray) -> pd.DataFrame:
    """A tidy table from an n x k matrix (columns subject, cond, y; subjects s0.., conditions A, B,
    C, ...)."""
    n, k = y.shape
    return pd.DataFrame({
        "subject": np.repeat([f"s{i}" for i in range(n)], k),
        "cond": np.tile([chr(65 + j) for j in range(k)], n),
        "y": y.ravel(),
    })


def scores(n: int = 6, k: int = 3, seed: int = 0, scale: float = 1.0) -> np.ndarray:
    """An n x k matrix of normal noise plus the condition's index (a clear effect), times `scale`."""
    rng = np.random.default_rng(seed)
    return (rng.normal(size=(n, k)) + np.arange(k)) * scale
