"""The database engine and the per-request session.

SQLite (the embedded default) runs in WAL mode with a busy timeout and foreign keys on;
PostgreSQL is used by URL (``postgresql+psycopg2://...``). The engine is created by
:func:`init_app` inside the app factory, never at import time, and disposed with the app.

Schema changes are additive: a column added after the first release is nullable, and
:func:`init_db` (``b2f study init-db``, or the app at start-up) adds the columns an older database
lacks with ``ALTER TABLE ... ADD COLUMN``. With ``CREATE_TABLES=False`` the app only checks and
refuses to start on an older database, naming the missing columns and the command that adds them.
"""

from __future__ import annotations

import logging
import secrets
import time

from flask import Flask, current_app, g
from sqlalchemy import Engine, create_engine, event, inspect, select, text
from sqlalchemy.exc import IntegrityError, OperationalError, ProgrammingError
from sqlalchemy.orm import Session, sessionmaker

from .models import Base, Setting

log = logging.getLogger(__name__)
SQLITE_BUSY_TIMEOUT_MS = 30_000
EXTENSION = "b2f_study_db"


def make_engine(url: str) -> Engine:
    """Create an engine for ``url`` with the settings this server needs."""
    if url.startswith("sqlite"):
        engine = create_engine(url, connect_args={"timeout": SQLITE_BUSY_TIMEOUT_MS / 1000})

        @event.listens_for(engine, "connect")
        def _sqlite_pragmas(dbapi_conn, _record):  # noqa: ANN001 - DBAPI objects
            cur = dbapi_conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute(f"PRAGMA busy_timeout={SQLITE_BUSY_TIMEOUT_MS}")
            cur.execute("PRAGMA foreign_keys=ON")
            cur.execute("PRAGMA synchronous=NORMAL")
            cur.close()

        return engine
    # no pool_pre_ping: it costs a round trip on every request. After a PostgreSQL restart the
    # first request on each stale connection fails (5xx, which the page retries with the same
    # key) and SQLAlchemy then replaces the pool's connections.
    return create_engine(url, pool_size=5, max_overflow=10, pool_recycle=3600)


def missing_columns(engine: Engine) -> list[tuple[str, str]]:
    """``(table, column)`` of every model column an existing table lacks (an older database)."""
    insp = inspect(engine)
    tables = set(insp.get_table_names())
    out = []
    for table in Base.metadata.sorted_tables:
        if table.name in tables:
            have = {c["name"] for c in insp.get_columns(table.name)}
            out += [(table.name, c.name) for c in table.columns if c.name not in have]
    return out


def upgrade_columns(engine: Engine) -> list[str]:
    """Add the nullable columns an older database lacks; returns ``table.column`` of each added."""
    added = []
    for table_name, column_name in missing_columns(engine):
        column = Base.metadata.tables[table_name].columns[column_name]
        if not column.nullable:
            raise ValueError(f"cannot upgrade {table_name}: new column {column_name} is NOT NULL")
        ddl = column.type.compile(dialect=engine.dialect)
        with engine.begin() as conn:
            conn.execute(text(f'ALTER TABLE {table_name} ADD COLUMN {column_name} {ddl}'))
        added.append(f"{table_name}.{column_name}")
        log.info("database upgraded: added column %s.%s", table_name, column_name)
    return added


def check_schema(engine: Engine) -> None:
    """Raise ``ValueError`` naming the missing columns of an older database."""
    missing = missing_columns(engine)
    if missing:
        cols = ", ".join(f"{t}.{c}" for t, c in missing)
        raise ValueError(f"the study database {engine.url.render_as_string(hide_password=True)} "
                         f"lacks columns {cols}: run 'b2f study init-db --db URL' to add them")


def init_db(engine: Engine) -> list[str]:
    """Create every table and add any missing column (idempotent); create the worker-hash salt.
    Returns ``table.column`` of each column added (:func:`upgrade_columns`)."""
    Base.metadata.create_all(engine)
    added = upgrade_columns(engine)
    with Session(engine) as session:
        if session.get(Setting, "worker_hash_salt") is None:
            session.add(Setting(key="worker_hash_salt", value=secrets.token_hex(16)))
            try:
                session.commit()
            except IntegrityError:  # another process created it first
                session.rollback()
    return added


def worker_hash_salt(session: Session) -> str:
    """The salt stored with the data; raises if the database was never initialized."""
    value = session.scalar(select(Setting.value).where(Setting.key == "worker_hash_salt"))
    if value is None:
        raise ValueError("the study database has no tables yet: run 'b2f study init-db'")
    return value


def init_app(app: Flask) -> None:
    """Attach an engine built from ``app.config['DATABASE_URL']`` and the session teardown."""
    engine = make_engine(app.config["DATABASE_URL"])
    app.extensions[EXTENSION] = sessionmaker(engine, expire_on_commit=False)
    app.extensions[EXTENSION + ".engine"] = engine
    if app.config.get("CREATE_TABLES", True):
        try:
            init_db(engine)
        except (IntegrityError, ProgrammingError, OperationalError):
            # several gunicorn workers creating the tables at once: one wins, the rest retry
            time.sleep(0.5)
            init_db(engine)
    else:
        check_schema(engine)
    app.teardown_appcontext(close_session)


def get_session() -> Session:
    """The request's session (created on first use, closed at teardown)."""
    if "db_session" not in g:
        g.db_session = current_app.extensions[EXTENSION]()
    return g.db_session


def close_session(_exc: BaseException | None = None) -> None:
    session = g.pop("db_session", None)
    if session is not None:
        session.close()
