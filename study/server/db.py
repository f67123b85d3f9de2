"""The database engine and the per-request session.

SQLite (the embedded default) runs in WAL mode with a busy timeout and foreign keys on;
PostgreSQL is used by URL (``postgresql+psycopg2://...``). The engine is created by
:func:`init_app` inside the app factory, never at import time, and disposed with the app.
"""

from __future__ import annotations

import logging
import secrets
import time

from flask import Flask, current_app, g
from sqlalchemy import Engine, create_engine, event, select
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
    return create_engine(url, pool_pre_ping=True, pool_size=5, max_overflow=10)


def init_db(engine: Engine) -> None:
    """Create every table (idempotent) and the worker-hash salt if there is none."""
    Base.metadata.create_all(engine)
    with Session(engine) as session:
        if session.get(Setting, "worker_hash_salt") is None:
            session.add(Setting(key="worker_hash_salt", value=secrets.token_hex(16)))
            try:
                session.commit()
            except IntegrityError:  # another process created it first
                session.rollback()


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
