"""Number and table formatting shared by the generated results pages."""

from __future__ import annotations

import math
from collections.abc import Sequence


def f3(x: float) -> str:
    """Three decimals; "–" for a missing figure (never "nan" on a page)."""
    return "–" if x is None or not math.isfinite(float(x)) else f"{float(x):.3f}"


def f2(x: float) -> str:
    """Two decimals; "–" for a missing figure."""
    return "–" if x is None or not math.isfinite(float(x)) else f"{float(x):.2f}"


def range_text(values: Sequence[float]) -> str:
    """"a–b" for several values (three decimals), the value itself for one."""
    vals = [float(v) for v in values if math.isfinite(float(v))]
    if not vals:
        return "–"
    lo, hi = min(vals), max(vals)
    return f3(lo) if f3(lo) == f3(hi) else f"{f3(lo)}–{f3(hi)}"


def md_table(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    """A markdown table's lines."""
    return ["| " + " | ".join(headers) + " |", "|" + " --- |" * len(headers),
            *["| " + " | ".join(str(c) for c in r) + " |" for r in rows]]
