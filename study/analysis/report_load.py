"""Reading a recordings folder for the report: `session.json` (the manifest) and `results.csv`
(tidy), each validated against the other, and the check that the participants' `.rrd` recordings
exist (the report only links them; it never opens them).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from study import names, results
from study.errors import UserError
from study.manifest import FILE, SessionManifest

COLUMNS = results.SESSION_FIELDS  # the tidy core every session table has (study.results)
ROBOT_METHOD = names.ROBOT_ROWS  # rows of the robot's behaviour (study.session.query_policy)


def load_session(folder: Path) -> SessionManifest:
    """Read and check `session.json` (study.manifest)."""
    return SessionManifest.read(folder / FILE)


def load_results(folder: Path, session: SessionManifest) -> pd.DataFrame:
    """Read `results.csv` and check it against the manifest (columns, labels, balance)."""
    path = folder / "results.csv"
    if not path.is_file():
        raise UserError(f"{path} is missing; the session runner writes it next to session.json.")
    try:
        df = pd.read_csv(path, dtype=results.dtypes(("participant", "task", "method", "measure")))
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


def load_trials(folder: Path, session: SessionManifest) -> pd.DataFrame | None:
    """Read `trials.csv` (one row per exchange); None for a folder without one (a session
    written before it existed). Its participants and tasks must be the manifest's."""
    path = folder / "trials.csv"
    if not path.is_file():
        return None
    try:
        df = pd.read_csv(path, dtype={**results.dtypes(results.TRIAL_FIELDS), "agree": str, "practice": str},
                         keep_default_na=False)
    except (UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError, OSError) as err:
        reason = " ".join(str(err).split())
        raise UserError(f"{path} is not a readable trials table ({reason}); regenerate it with "
                        "`leapt-study run` on the same folder.") from None
    missing = [c for c in results.TRIAL_FIELDS if c not in df.columns]
    if missing:
        raise UserError(f"{path} lacks column(s) {', '.join(missing)}; regenerate it with `leapt-study run`.")
    for col in ("agree", "practice"):
        bad = ~df[col].isin(["True", "False"])
        if bad.any():
            raise UserError(f"{path}: column '{col}' holds {df[col][bad].iloc[0]!r} on line "
                            f"{int(np.flatnonzero(bad.to_numpy())[0]) + 2}; it must be True or False.")
        df[col] = df[col] == "True"
    df["response_time"] = pd.to_numeric(df["response_time"], errors="coerce")
    for col, allowed in (("participant", [p.id for p in session.participants]), ("task", session.tasks)):
        extra = sorted(set(df[col]) - set(allowed))
        if extra:
            raise UserError(f"{path}: column '{col}' has {', '.join(extra[:3])} which session.json does "
                            "not list; regenerate it with `leapt-study run`.")
    return df


def _check_labels(df: pd.DataFrame, session: SessionManifest, path: Path) -> None:
    """Participants, tasks and methods in the table must be those of the manifest."""
    known = {"participant": [p.id for p in session.participants],
             "task": session.tasks, "method": session.methods
             + ([ROBOT_METHOD] if session.query_design else [])}  # the robot's own measures
    for col, allowed in known.items():
        extra = sorted(set(df[col].astype(str)) - set(map(str, allowed)))
        if extra:
            raise UserError(f"{path}: column '{col}' has {', '.join(extra[:3])} which "
                            f"session.json does not list; add it to the manifest or remove "
                            "those rows.")


def _check_balance(df: pd.DataFrame, session: SessionManifest, path: Path) -> None:
    """Every participant x task x method has the dependent variable."""
    dv = df[df["measure"] == session.dv]
    if dv.empty:
        raise UserError(f"{path}: column 'measure' never equals '{session.dv}' (the 'dv' of "
                        "session.json); record it or fix the manifest.")
    have = set(zip(dv["participant"], dv["task"], dv["method"], strict=True))
    for p in session.participants:
        for t in session.tasks:
            for m in session.methods:
                if (p.id, t, m) not in have:
                    raise UserError(
                        f"{path} is unbalanced: participant '{p.id}' has no "
                        f"'{session.dv}' rows for task '{t}', method '{m}'; rerun that "
                        "block or remove the participant from session.json.")


def recording_problems(session: SessionManifest, folder: Path) -> list[str]:
    """The participants' recordings that are missing or empty (the report still links them)."""
    problems = []
    for p in session.participants:
        if p.recording is None:  # record = "none": nothing to link
            continue
        path = folder / p.recording
        if not path.is_file():
            problems.append(f"{path} is missing")
        elif path.stat().st_size == 0:
            problems.append(f"{path} is empty (0 bytes)")
    return problems
