"""Read a response export (CSV file, DataFrame, or a database table/query) into a validated table."""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import pandas as pd
import sqlalchemy as sa

from analysis.schema import validate_responses

log = logging.getLogger(__name__)

#: what :func:`load_responses` accepts
Source = str | os.PathLike | pd.DataFrame | Any


def _looks_like_url(text: str) -> bool:
    head = text.split("://", 1)[0]
    return "://" in text and head.replace("+", "").replace("-", "").isalnum() and len(head) > 1


def _read_sql(source: Any, table: str, query: Any | None) -> pd.DataFrame:
    engine = sa.create_engine(source) if isinstance(source, str) else source
    try:
        if query is None:
            if not sa.inspect(engine).has_table(table):
                raise ValueError(f"{getattr(engine, 'url', engine)!r}: no table {table!r}")
            selectable: Any = sa.select(sa.Table(table, sa.MetaData(), autoload_with=engine))
        elif isinstance(query, str):
            selectable = sa.text(query)
        else:
            selectable = query
        if isinstance(engine, sa.Connection):
            return pd.read_sql(selectable, engine)
        with engine.connect() as conn:
            return pd.read_sql(selectable, conn)
    finally:
        if isinstance(source, str):
            engine.dispose()


def load_responses(source: Source, *, table: str = "responses", query: Any | None = None
                   ) -> pd.DataFrame:
    """Load and validate responses into a long DataFrame (one row per answer).

    Parameters
    ----------
    source : a CSV path; a DataFrame with the schema's columns; a SQLAlchemy database URL
        (``"sqlite:///study.db"``, ``"postgresql://..."``) or an ``Engine``/``Connection``.
    table : the table to read from a database (ignored for CSV/DataFrame).
    query : instead of ``table``, a SQL string or SQLAlchemy selectable returning the schema's
        columns.

    Returns
    -------
    The typed table from :func:`analysis.schema.validate_responses`.

    Raises
    ------
    FileNotFoundError for a missing CSV; ``ValueError`` (``ResponseSchemaError``) naming the
    row/column of any schema problem.
    """
    if isinstance(source, pd.DataFrame):
        return validate_responses(source, source="DataFrame")
    if isinstance(source, (str, os.PathLike)) and not (
            isinstance(source, str) and _looks_like_url(source)):
        path = Path(source)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such responses file")
        # Strings only: validation reports the exact text of a bad cell.
        raw = pd.read_csv(path, dtype=str, keep_default_na=False)
        log.info("read %d answers from %s", len(raw), path)
        return validate_responses(raw, source=str(path))
    raw = _read_sql(source, table, query)
    name = query if isinstance(query, str) else table
    log.info("read %d answers from the database (%s)", len(raw), name)
    return validate_responses(raw, source=f"database {name}")
