"""Input tables of the repeated-measures analysis: read a tidy CSV, validate it, and turn it into
a complete subjects x conditions matrix (`prepare` -> `Prepared`).

Every input problem that makes AnovaRM or pingouin return NaN or a silently averaged number is
refused here with a `UserError` (or, for missing cells, handled by complete-case deletion that is
reported in the result's notes).
"""

from __future__ import annotations

import math
import sys
from itertools import combinations
from pathlib import Path

import numpy as np
import pandas as pd

from study.analysis import cost
from study.analysis.rm_results import Prepared
from study.errors import UserError

MISSING_POLICIES = ("drop", "error")
AGGREGATIONS = (None, "mean")


def _where(source: str | None) -> str:
    """'in FILE' or 'in the input table'."""
    return f"in {source}" if source else "in the input table"


def _check_columns(df: pd.DataFrame, cols: dict[str, str], source: str | None) -> None:
    """Every named column must exist and the three names must differ."""
    for role, col in cols.items():
        if col not in df.columns:
            have = ", ".join(map(str, df.columns))
            raise UserError(
                f"column '{col}' (--{role}) is not {_where(source)}; columns are: {have}; "
                f"pass one of them as --{role}."
            )
    if len(set(cols.values())) != len(cols):
        raise UserError(
            f"--dv, --within and --subject must name three different columns {_where(source)}, "
            f"got {', '.join(cols.values())}."
        )
    if len(df) == 0:
        raise UserError(f"the table {_where(source)} has no data rows; export the results first.")


def _check_labels(df: pd.DataFrame, col: str, role: str, source: str | None) -> None:
    """Subject and condition labels must be present in every row."""
    bad = df[col].isna() | (df[col].astype(str).str.strip() == "")
    if bad.any():
        rows = ", ".join(str(i + 2) for i in np.flatnonzero(bad.to_numpy())[:5])
        raise UserError(
            f"column '{col}' (--{role}) {_where(source)} is empty in row(s) {rows} "
            f"(file line numbers); fill in the {role} label or delete those rows."
        )


def _numeric_dv(df: pd.DataFrame, dv: str, source: str | None) -> pd.Series:
    """The dv as floats; non-numeric text and infinities are refused, NaN means missing."""
    raw = df[dv]
    values = pd.to_numeric(raw, errors="coerce").astype(float)
    text = values.isna() & raw.notna() & (raw.astype(str).str.strip().str.lower() != "nan")
    text &= raw.astype(str).str.strip() != ""
    if text.any():
        i = int(np.flatnonzero(text.to_numpy())[0])
        raise UserError(
            f"column '{dv}' (--dv) {_where(source)} holds non-numeric value {raw.iloc[i]!r} in "
            f"row {i + 2} (file line) and {int(text.sum())} such row(s) in all; "
            "fix or delete them so that every value is a number."
        )
    inf = np.isinf(values.to_numpy())
    if inf.any():
        i = int(np.flatnonzero(inf)[0])
        raise UserError(
            f"column '{dv}' (--dv) {_where(source)} holds an infinite value in row {i + 2} "
            "(file line); replace it with a finite number or leave the cell empty (missing)."
        )
    return values


def _resolve_order(levels: list[str], order: list[str] | None, within: str,
                   source: str | None) -> list[str]:
    """The condition order: `order` if given (must match the levels exactly), else first seen."""
    if order is None:
        return levels
    order = [str(o) for o in order]
    unknown = [o for o in order if o not in levels]
    missing = [lv for lv in levels if lv not in order]
    if unknown or missing or len(set(order)) != len(order):
        raise UserError(
            f"the condition order for column '{within}' (--within) {_where(source)} must list "
            f"each level once; levels are {', '.join(levels)}"
            + (f"; unknown: {', '.join(unknown)}" if unknown else "")
            + (f"; not listed: {', '.join(missing)}" if missing else "")
            + "; fix --order."
        )
    return order


def _to_cells(df: pd.DataFrame, dv: str, within: str, subject: str, aggregation: str | None,
              source: str | None) -> tuple[pd.DataFrame, int]:
    """One value per subject x condition: refuse duplicates unless aggregation='mean'."""
    counts = df.groupby([subject, within], sort=False).size()
    dup = counts[counts > 1]
    if len(dup) and aggregation is None:
        (s, c), m = dup.index[0], int(dup.iloc[0])
        raise UserError(
            f"{_where(source).capitalize()}, subject '{s}' has {m} rows for {within} = '{c}' "
            f"({len(dup)} subject x condition cell(s) have duplicates); keep one row per cell "
            "or pass --aggregate mean to average them explicitly."
        )
    n_nan = int(df[dv].isna().sum()) if aggregation else 0
    cells = df.groupby([subject, within], sort=False)[dv].mean().reset_index()
    return cells, n_nan


def _complete_cases(wide: pd.DataFrame, missing: str, within: str, subject: str,
                    source: str | None) -> tuple[pd.DataFrame, list[str]]:
    """Drop subjects with a missing cell (reported), or refuse when missing='error'."""
    incomplete = wide.isna().any(axis=1)
    dropped = [str(s) for s in wide.index[incomplete]]
    if dropped and missing == "error":
        s = dropped[0]
        lacking = [str(c) for c in wide.columns[wide.loc[wide.index[incomplete][0]].isna()]]
        raise UserError(
            f"{_where(source).capitalize()}, subject '{s}' ({subject}) has no value for "
            f"{within} = {', '.join(lacking)} ({len(dropped)} incomplete subject(s)); add the "
            "missing rows or pass --missing drop to analyse complete cases only."
        )
    return wide.loc[~incomplete], dropped


# Sums of squares of values up to _huge(size) in magnitude stay finite (with a 4x margin for the
# paired differences); spreads below _TINY would make the squares subnormal (precision lost).
_TINY = 1e-150


def _huge(size: int) -> float:
    return math.sqrt(sys.float_info.max / (4.0 * size))


def _check_matrix(wide: pd.DataFrame, dv: str, within: str, source: str | None,
                  n_dropped: int) -> None:
    """n >= 2, k >= 2, some variance, squares representable, non-zero error variance, no
    degenerate pair. Every tolerance is relative to the data's own scale."""
    n, k = wide.shape
    if k < 2:
        raise UserError(
            f"column '{within}' (--within) {_where(source)} has {k} level(s); a repeated-measures "
            "analysis needs at least two conditions per subject."
        )
    if n < 2:
        extra = f" after dropping {n_dropped} incomplete subject(s)" if n_dropped else ""
        raise UserError(
            f"only {n} complete subject(s) remain {_where(source)}{extra}; the analysis of "
            f"'{dv}' needs at least two subjects with a value in every condition."
        )
    y = wide.to_numpy(float)
    big = float(np.max(np.abs(y)))
    if big == 0.0 or float(np.ptp(y)) <= 1e-12 * big:
        raise UserError(
            f"every value of '{dv}' (--dv) {_where(source)} is {y.flat[0]:g} (to 12 significant "
            "digits); there is no variance to analyse, check that the right column was exported."
        )
    if big > _huge(y.size):
        raise UserError(
            f"values of '{dv}' (--dv) {_where(source)} reach {big:.3g}, so their sums of squares "
            f"overflow double precision; rescale the column (e.g. divide it by 1e{int(math.log10(big)) - 3}) "
            "and rerun."
        )
    z = (y - y.mean()) / big  # |z| <= 2: scale-free from here on
    spread = float(np.max(np.abs(z))) * big
    if spread < _TINY:
        raise UserError(
            f"the values of '{dv}' (--dv) {_where(source)} differ by at most {spread:.3g}, so "
            "their squares underflow double precision; rescale the column (e.g. multiply it by "
            f"1e{-int(math.log10(spread)) - 3}) and rerun."
        )
    resid = z - z.mean(axis=1, keepdims=True) - z.mean(axis=0, keepdims=True)
    if float(np.sum(resid**2)) <= 1e-20 * float(np.sum(z**2)):
        raise UserError(
            f"the error (subject x condition) variance of '{dv}' {_where(source)} is zero, so F "
            "is undefined; every subject shows exactly the same condition effect, check the export."
        )
    for i, j in combinations(range(k), 2):
        d = z[:, i] - z[:, j]
        if np.ptp(d) <= 1e-12:
            same = abs(d[0]) <= 1e-12
            what = "identical values" if same else f"a constant difference ({d[0] * big:g})"
            raise UserError(
                f"conditions '{wide.columns[i]}' and '{wide.columns[j]}' of '{within}' "
                f"{_where(source)} have {what} for every subject, so their paired test and the "
                f"error variance of '{dv}' are degenerate; check the export or remove one condition."
            )


def _check_levels(levels: list[str], within: str, max_levels: int, source: str | None) -> None:
    """A within factor of more than `max_levels` levels is refused (its k(k - 1)/2 post-hocs)."""
    if max_levels < 2:
        raise UserError(f"--max-levels must be at least 2 (a within factor has two or more levels), "
                        f"got {max_levels}.")
    k = len(levels)
    if k > max_levels:
        raise UserError(
            f"column '{within}' (--within) {_where(source)} has {k} levels, more than the "
            f"{max_levels} a within factor may have ({cost.pairs(k):,} pairwise comparisons, "
            f"{cost.duration(cost.rm_seconds(0, k))}); pass --max-levels {k} to allow them, or "
            "check that --within names the condition column.")


def prepare(df: pd.DataFrame, dv: str, within: str, subject: str,
            order: list[str] | None = None, aggregation: str | None = None,
            missing: str = "drop", source: str | None = None,
            max_levels: int = cost.MAX_LEVELS) -> Prepared:
    """Validate a tidy table and turn it into a complete subjects x conditions matrix."""
    if aggregation not in AGGREGATIONS:
        raise UserError(f"aggregation must be one of none, mean; got {aggregation!r}.")
    if missing not in MISSING_POLICIES:
        raise UserError(f"missing must be one of drop, error; got {missing!r}.")
    _check_columns(df, {"dv": dv, "within": within, "subject": subject}, source)
    _check_labels(df, subject, "subject", source)
    _check_labels(df, within, "within", source)
    _check_levels(list(pd.unique(df[within].astype(str).str.strip())), within, max_levels, source)
    data = pd.DataFrame({
        subject: df[subject].astype(str).str.strip(),
        within: df[within].astype(str).str.strip(),
        dv: _numeric_dv(df, dv, source),
    })
    levels = list(dict.fromkeys(data[within]))
    conds = _resolve_order(levels, order, within, source)
    cells, n_nan = _to_cells(data, dv, within, subject, aggregation, source)
    subjects = list(dict.fromkeys(data[subject]))
    wide = cells.pivot(index=subject, columns=within, values=dv).reindex(
        index=subjects, columns=conds)
    wide, dropped = _complete_cases(wide, missing, within, subject, source)
    _check_matrix(wide, dv, within, source, len(dropped))
    prep = Prepared(wide=wide, dv=dv, within=within, subject=subject, source=source,
                    n_rows=len(df), aggregation=aggregation, n_nan_rows_ignored=n_nan,
                    dropped_subjects=dropped)
    _add_notes(prep)
    return prep


def _add_notes(prep: Prepared) -> None:
    """Human-readable notes on every explicit handling that changed the data."""
    if prep.aggregation:
        prep.notes.append(
            f"Several rows per subject x condition were averaged (--aggregate {prep.aggregation})"
            + (f"; {prep.n_nan_rows_ignored} empty/NaN row(s) were ignored." if
               prep.n_nan_rows_ignored else ".")
        )
    if prep.dropped_subjects:
        prep.notes.append(
            f"{len(prep.dropped_subjects)} subject(s) with a missing condition were dropped "
            f"(complete cases): {', '.join(prep.dropped_subjects)}."
        )
    if prep.n < prep.k:
        prep.notes.append(
            f"Fewer subjects ({prep.n}) than conditions ({prep.k}): Mauchly's test is not "
            "possible; the Greenhouse-Geisser corrected test is reported."
        )



def read_csv(path: str) -> pd.DataFrame:
    """Read a tidy CSV as strings (so that the dv check sees the raw text)."""
    p = Path(path)
    if p.is_dir():
        raise UserError(f"{path} is a folder, not a CSV file; pass the path of a tidy CSV "
                        "(for a recordings folder: its results.csv).")
    try:
        return pd.read_csv(p, dtype=str, keep_default_na=False, na_values=["", "NA", "NaN",
                                                                           "nan"])
    except FileNotFoundError as err:
        raise UserError(f"file {path} does not exist; pass the path of a tidy CSV.") from err
    except UnicodeDecodeError as err:
        raise UserError(f"file {path} is not UTF-8 text (byte {err.start}: {err.reason}); "
                        "export it as a UTF-8 CSV.") from err
    except (pd.errors.ParserError, pd.errors.EmptyDataError) as err:
        reason = " ".join(str(err).split())
        raise UserError(f"file {path} is not a readable CSV ({reason}); export it as CSV.") from err
    except OSError as err:
        raise UserError(f"file {path} cannot be read ({err.strerror}); check the path and its "
                        "permissions.") from err
