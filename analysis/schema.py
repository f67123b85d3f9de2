"""The response schema: the contract between the study server's export and the analysis.

One row per answer; ``docs/response_schema.md`` is the reference for every column. The functions
here turn a raw table (strings from a CSV, or typed values from a database) into a typed
DataFrame, or raise :class:`ResponseSchemaError` naming the row and the column of each problem.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from contracts.responses import (
    COLUMNS,
    KINDS,
    LATER_COLUMNS,
    PLATFORMS,
    SCALE_VALUES,
    SIDES,
)

log = logging.getLogger(__name__)

#: the A/B scale (the manifest's scale values), from "A is much better" to "B is much better"
RESPONSES: tuple[str, ...] = SCALE_VALUES

_TRUE = {"true", "1", "yes", "t", "y"}
_FALSE = {"false", "0", "no", "f", "n"}
#: columns that must be the same on every row of one participant
_PER_PARTICIPANT = ("study", "platform", "worker_hash", "completed", "timing_flag")
#: at most this many problems are listed in the message (all are kept in ``.problems``)
_MAX_LISTED = 5


@dataclass(frozen=True)
class Problem:
    """One validation problem: ``row`` is the 0-based data row (the CSV line is ``row + 2``)."""

    row: int | None
    column: str | None
    message: str

    def __str__(self) -> str:
        where = []
        if self.row is not None:
            where.append(f"row {self.row} (CSV line {self.row + 2})")
        if self.column is not None:
            where.append(f"column {self.column!r}")
        return (", ".join(where) + ": " if where else "") + self.message


class ResponseSchemaError(ValueError):
    """Raised by :func:`validate_responses`; ``problems`` lists every :class:`Problem` found."""

    def __init__(self, problems: list[Problem], source: str | None = None):
        self.problems = problems
        head = f"{source}: " if source else ""
        listed = "; ".join(str(p) for p in problems[:_MAX_LISTED])
        more = f" (and {len(problems) - _MAX_LISTED} more)" if len(problems) > _MAX_LISTED else ""
        super().__init__(f"{head}invalid responses: {listed}{more}")


def _blank(values: pd.Series) -> pd.Series:
    """True where a cell is missing or an empty/whitespace string."""
    as_str = values.astype("string").str.strip()
    return values.isna() | as_str.isna() | (as_str == "")


def _text(df: pd.DataFrame, column: str, problems: list[Problem], *, required: bool = True,
          allowed: tuple[str, ...] | None = None) -> pd.Series:
    raw = df[column]
    blank = _blank(raw)
    out = raw.astype("string").str.strip().where(~blank, pd.NA)
    if required:
        for row in np.flatnonzero(blank.to_numpy()):
            problems.append(Problem(int(row), column, "empty value"))
    if allowed is not None:
        bad = ~blank & ~out.isin(allowed).fillna(False)
        for row in np.flatnonzero(bad.to_numpy()):
            problems.append(Problem(int(row), column,
                                    f"unknown value {out.iloc[row]!r}; allowed: {', '.join(allowed)}"))
    return out.astype(object).where(out.notna(), None)


def _number(df: pd.DataFrame, column: str, problems: list[Problem], *, integer: bool,
            minimum: float | None, required: bool) -> pd.Series:
    raw = df[column]
    blank = _blank(raw)
    num = pd.to_numeric(raw.where(~blank, None), errors="coerce").astype("float64")
    for row in np.flatnonzero((~blank & num.isna()).to_numpy()):
        problems.append(Problem(int(row), column, f"not a number: {raw.iloc[row]!r}"))
    if required:
        for row in np.flatnonzero(blank.to_numpy()):
            problems.append(Problem(int(row), column, "empty value"))
    if integer:
        frac = num.notna() & (num != np.round(num))
        for row in np.flatnonzero(frac.to_numpy()):
            problems.append(Problem(int(row), column, f"not an integer: {raw.iloc[row]!r}"))
    if minimum is not None:
        low = num.notna() & (num < minimum)
        for row in np.flatnonzero(low.to_numpy()):
            problems.append(Problem(int(row), column, f"{raw.iloc[row]!r} is below {minimum:g}"))
    return num.round().astype("Int64") if integer else num


def _bool_cell(value: Any) -> bool | str:
    """A cell read as ``True``/``False``, or its stripped, lower-cased text when it is neither
    (``""`` for an empty cell)."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    text = "" if value is None or (isinstance(value, float) and np.isnan(value)) else str(value)
    text = text.strip().lower()
    return True if text in _TRUE else False if text in _FALSE else text


def _boolean(df: pd.DataFrame, column: str, problems: list[Problem]) -> pd.Series:
    out = []
    for row, value in enumerate(df[column].tolist()):
        cell = _bool_cell(value)
        if not isinstance(cell, bool):
            problems.append(Problem(row, column, f"not a boolean: {value!r} (use true/false)"))
            cell = False
        out.append(cell)
    return pd.Series(out, index=df.index, dtype=bool)


def _optional_boolean(df: pd.DataFrame, column: str, problems: list[Problem]) -> pd.Series:
    """A nullable boolean (``boolean`` dtype): empty cells are ``<NA>`` (not judged)."""
    out = []
    for row, value in enumerate(df[column].tolist()):
        cell = pd.NA if value is pd.NA else _bool_cell(value)
        if isinstance(cell, str):
            if cell:
                problems.append(Problem(row, column, f"not a boolean: {value!r} (use true/false or empty)"))
            cell = pd.NA
        out.append(cell)
    return pd.Series(out, index=df.index, dtype="boolean")


def _timestamp(df: pd.DataFrame, column: str, problems: list[Problem]) -> pd.Series:
    raw = df[column]
    try:  # fast path: every value parses (strings with mixed offsets, or datetimes)
        fast = pd.to_datetime(raw, utc=True, format="ISO8601", errors="raise")
        if not fast.isna().any():
            return fast
    except (ValueError, TypeError):
        pass
    out = []
    for row, value in enumerate(df[column].tolist()):
        try:
            if value is None or (isinstance(value, str) and not value.strip()):
                raise ValueError("empty")
            ts = pd.Timestamp(value.strip() if isinstance(value, str) else value)
            if pd.isna(ts):
                raise ValueError("empty")
            ts = ts.tz_localize("UTC") if ts.tzinfo is None else ts.tz_convert("UTC")
            out.append(ts)
        except (ValueError, TypeError):
            problems.append(Problem(row, column, f"not an ISO 8601 time: {value!r}"))
            out.append(pd.NaT)
    return pd.Series(pd.to_datetime(out, utc=True), index=df.index)


def _typed(df: pd.DataFrame, problems: list[Problem]) -> pd.DataFrame:
    """A copy of ``df`` with every schema column typed; each bad value is added to ``problems``."""
    out = df.copy()
    for column in ("study", "participant", "stimulus", "clip", "baseline", "question"):
        out[column] = _text(df, column, problems)
    out["experiment"] = _text(df, "experiment", problems, required=False)
    out["worker_hash"] = _text(df, "worker_hash", problems, required=False)
    out["platform"] = _text(df, "platform", problems, allowed=PLATFORMS)
    out["kind"] = _text(df, "kind", problems, allowed=KINDS)
    out["method_side"] = _text(df, "method_side", problems, allowed=SIDES)
    out["response"] = _text(df, "response", problems, allowed=RESPONSES)
    out["trial"] = _number(df, "trial", problems, integer=True, minimum=1, required=True)
    out["plays"] = _number(df, "plays", problems, integer=True, minimum=0, required=True)
    out["rt_ms"] = _number(df, "rt_ms", problems, integer=False, minimum=None, required=False)
    out["completed"] = _boolean(df, "completed", problems)
    out["answered_at"] = _timestamp(df, "answered_at", problems)
    out["timing_flag"] = _optional_boolean(df, "timing_flag", problems)
    if "expected" in df.columns:
        out["expected"] = _text(df, "expected", problems, required=False, allowed=RESPONSES)
    return out


def _cross_row_problems(out: pd.DataFrame) -> list[Problem]:
    """Problems across rows: a main trial without an experiment, a duplicated
    ``(participant, trial, question)``, a participant whose per-participant columns differ."""
    problems: list[Problem] = []
    main_without = (out["kind"] == "main") & out["experiment"].isna()
    for row in np.flatnonzero(main_without.to_numpy()):
        problems.append(Problem(int(row), "experiment", "empty value in a main trial"))

    key = ["participant", "trial", "question"]
    dup = out.duplicated(key, keep=False) & out[key].notna().all(axis=1)
    if dup.any():
        for _, group in out[dup].groupby(key, sort=False):
            rows = group.index.tolist()
            problems.append(Problem(
                int(rows[1]), "participant/trial/question",
                f"duplicate of row {rows[0]}: "
                f"{tuple(v.item() if hasattr(v, 'item') else v for v in group.iloc[0][key])}"))

    for column in _PER_PARTICIPANT:
        n_values = out.groupby("participant", dropna=True)[column].nunique(dropna=False)
        for participant in n_values.index[n_values > 1]:
            rows = out.index[out["participant"] == participant]
            values = out.loc[rows, column]
            first_other = rows[(values != values.iloc[0]).to_numpy()][0]
            problems.append(Problem(
                int(first_other), column,
                f"participant {participant!r} has more than one value ({values.iloc[0]!r} in row "
                f"{rows[0]})"))
    return problems


def validate_responses(data: pd.DataFrame, *, source: str | None = None) -> pd.DataFrame:
    """Check a raw response table against the schema and return a typed copy.

    Parameters
    ----------
    data : one row per answer with (at least) the columns :data:`COLUMNS`; values may be strings
        (as read from a CSV) or typed (as read from a database).
    source : a name for error messages (the file or table).

    Returns
    -------
    DataFrame with the columns :data:`COLUMNS` (plus any others, kept as they were), a fresh
    ``RangeIndex``; ``trial``/``plays`` as ``Int64``, ``rt_ms`` float (NaN where unknown),
    ``completed`` bool, ``answered_at`` UTC timestamps, ``experiment`` ``None`` where empty,
    ``timing_flag`` nullable ``boolean`` (``<NA>``: not judged; a table without the column, e.g.
    an export of an older server, gets it all ``<NA>``).

    Raises
    ------
    ResponseSchemaError (a ``ValueError``) naming the row and column of each problem: a missing
    column, an empty required value, an unknown response/kind/side/platform value, a
    non-number, a duplicated ``(participant, trial, question)``, a participant whose ``study``,
    ``platform``, ``worker_hash`` or ``completed`` differs between rows, or a main trial without
    an experiment.
    """
    missing = [c for c in COLUMNS if c not in data.columns and c not in LATER_COLUMNS]
    if missing:
        raise ResponseSchemaError(
            [Problem(None, c, "missing column") for c in missing], source)
    df = data.reset_index(drop=True)
    for column in LATER_COLUMNS:
        if column not in df.columns:
            df[column] = None
    problems: list[Problem] = []
    out = _typed(df, problems)
    problems += _cross_row_problems(out)
    if problems:
        problems.sort(key=lambda p: (-1 if p.row is None else p.row, p.column or ""))
        raise ResponseSchemaError(problems, source)
    log.debug("validated %d answers from %d participants", len(out), out["participant"].nunique())
    return out
