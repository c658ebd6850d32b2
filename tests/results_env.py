"""The committed results the page and report tests read, and slices of them that are quick to
analyse."""

from __future__ import annotations

import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ACTIVE = ROOT / "results" / "active"
#: the active study's first participants, one per Williams order of its three conditions: its
#: query-policy analysis takes about half a minute here for all twelve, about a second for these
ACTIVE_SLICE = 6


def copy_active_slice(dst: Path, n: int = ACTIVE_SLICE) -> Path:
    """`dst`: the active study's session.json and results.csv of its first `n` participants (the
    rows as committed)."""
    session = json.loads((ACTIVE / "session.json").read_text(encoding="utf-8"))
    keep = {p["id"] for p in session["participants"][:n]}
    session["participants"] = [p for p in session["participants"] if p["id"] in keep]
    session["design"] = [d for d in session["design"] if d["id"] in keep]
    dst.mkdir(parents=True)
    (dst / "session.json").write_text(json.dumps(session, indent=2), encoding="utf-8")
    head, *rows = (ACTIVE / "results.csv").read_text(encoding="utf-8").splitlines(keepends=True)
    assert head.split(",")[1] == "participant", head
    (dst / "results.csv").write_text(head + "".join(r for r in rows if r.split(",")[1] in keep), encoding="utf-8")
    return dst
