"""Reading a recordings folder for the report: `session.json` (the manifest) and `results.csv`
(tidy), each validated against the other, and the check that the participants' `.rrd` recordings
exist (the report only links them; it never opens them).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from study import names, results
from study.errors import UserError

COLUMNS = results.SESSION_FIELDS  # the tidy core every session table has (study.results)
SESSION_FIELDS: dict[str, type | tuple[type, ...]] = {
    "study": str, "protocol_file": str, "protocol_sha256": str, "code_version": str,
    "tasks": list, "methods": list, "episodes_per_task": int, "dv": str,
    "participants": list, "created": str,
}
PARTICIPANT_FIELDS: dict[str, type | tuple[type, ...]] = {
    "id": str, "kind": str, "task_order": list, "seed": int, "recording": (str, type(None)),  # None: record = "none"
}
ROBOT_METHOD = names.ROBOT_ROWS  # rows of the robot's behaviour (study.session.query_policy)


def _field_error(path: Path, where: str, key: str, want: str) -> UserError:
    """A UserError naming the manifest file and the field."""
    return UserError(f"{path}: field '{where}{key}' must be {want}; fix the manifest "
                     "(it is written by the session runner).")


def _check_fields(obj: Any, spec: dict, path: Path, where: str) -> None:
    """Every key in spec is present with the right type."""
    if not isinstance(obj, dict):
        raise UserError(f"{path}: '{where or 'the top level'}' must be a JSON object.")
    for key, typ in spec.items():
        val = obj.get(key)
        if key not in obj or not isinstance(val, typ) or (typ is int and isinstance(val, bool)):
            raise _field_error(path, where, key, f"a {getattr(typ, '__name__', typ)}"
                               + (" (missing)" if key not in obj else ""))


def load_session(folder: Path) -> dict[str, Any]:
    """Read and validate `session.json`."""
    path = folder / "session.json"
    if not path.is_file():
        raise UserError(f"{path} is missing; pass a recordings folder written by the session "
                        "runner (session.json + results.csv).")
    try:
        session = json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as err:
        raise UserError(f"{path} is not UTF-8 text (byte {err.start}: {err.reason}); regenerate it "
                        "with `leapt-study run`.") from None
    except json.JSONDecodeError as err:
        raise UserError(f"{path} is not valid JSON ({err}); fix or regenerate it.") from err
    except OSError as err:
        raise UserError(f"{path} cannot be read ({err.strerror}); check its permissions.") from None
    _check_fields(session, SESSION_FIELDS, path, "")
    for key in ("tasks", "methods", "participants"):
        if not session[key]:
            raise _field_error(path, "", key, "a non-empty list")
    ids = []
    for i, p in enumerate(session["participants"]):
        _check_fields(p, PARTICIPANT_FIELDS, path, f"participants[{i}].")
        if p["kind"] not in ("scripted", "replay"):
            raise _field_error(path, f"participants[{i}].", "kind", "'scripted' or 'replay'")
        if sorted(p["task_order"]) != sorted(session["tasks"]):
            raise _field_error(path, f"participants[{i}].", "task_order",
                               "an ordering of 'tasks'")
        ids.append(p["id"])
    if len(set(ids)) != len(ids):
        raise _field_error(path, "participants[].", "id", "unique")
    return session


def load_results(folder: Path, session: dict[str, Any]) -> pd.DataFrame:
    """Read `results.csv` and check it against the manifest (columns, labels, balance)."""
    path = folder / "results.csv"
    if not path.is_file():
        raise UserError(f"{path} is missing; the session runner writes it next to session.json.")
    try:
        df = pd.read_csv(path, dtype={"participant": str, "task": str, "method": str,
                                      "measure": str})
    except UnicodeDecodeError as err:
        raise UserError(f"{path} is not UTF-8 text (byte {err.start}: {err.reason}); regenerate it "
                        "with `leapt-study run`.") from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError) as err:
        reason = " ".join(str(err).split())
        raise UserError(f"{path} is not a readable CSV ({reason}); regenerate it.") from err
    except OSError as err:
        raise UserError(f"{path} cannot be read ({err.strerror}); check its permissions.") from None
    missing = [c for c in COLUMNS if c not in df.columns]
    if missing:
        raise UserError(f"{path} lacks column(s) {', '.join(missing)}; it needs "
                        f"{', '.join(COLUMNS)}.")
    value = pd.to_numeric(df["value"], errors="coerce")
    if value.isna().any() or not np.isfinite(value).all():
        row = int(np.flatnonzero(~np.isfinite(value.fillna(np.inf).to_numpy()))[0]) + 2
        raise UserError(f"{path}: column 'value' has a missing or non-numeric value on line "
                        f"{row}; every value must be a finite number.")
    df["value"] = value.astype(float)
    _check_labels(df, session, path)
    _check_balance(df, session, path)
    return df


def _check_labels(df: pd.DataFrame, session: dict[str, Any], path: Path) -> None:
    """Participants, tasks and methods in the table must be those of the manifest."""
    known = {"participant": [p["id"] for p in session["participants"]],
             "task": session["tasks"], "method": session["methods"]
             + ([ROBOT_METHOD] if "conditions" in session else [])}  # the robot's own measures
    for col, allowed in known.items():
        extra = sorted(set(df[col].astype(str)) - set(map(str, allowed)))
        if extra:
            raise UserError(f"{path}: column '{col}' has {', '.join(extra[:3])} which "
                            f"session.json does not list; add it to the manifest or remove "
                            "those rows.")


def _check_balance(df: pd.DataFrame, session: dict[str, Any], path: Path) -> None:
    """Every participant x task x method has the dependent variable."""
    dv = df[df["measure"] == session["dv"]]
    if dv.empty:
        raise UserError(f"{path}: column 'measure' never equals '{session['dv']}' (the 'dv' of "
                        "session.json); record it or fix the manifest.")
    have = set(zip(dv["participant"], dv["task"], dv["method"], strict=True))
    for p in session["participants"]:
        for t in session["tasks"]:
            for m in session["methods"]:
                if (p["id"], t, m) not in have:
                    raise UserError(
                        f"{path} is unbalanced: participant '{p['id']}' has no "
                        f"'{session['dv']}' rows for task '{t}', method '{m}'; rerun that "
                        "block or remove the participant from session.json.")


def recording_problems(session: dict[str, Any], folder: Path) -> list[str]:
    """The participants' recordings that are missing or empty (the report still links them)."""
    problems = []
    for p in session["participants"]:
        if p.get("recording") is None:  # record = "none": nothing to link
            continue
        path = folder / p["recording"]
        if not path.is_file():
            problems.append(f"{path} is missing")
        elif path.stat().st_size == 0:
            problems.append(f"{path} is empty (0 bytes)")
    return problems
