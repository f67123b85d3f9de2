"""The framework's floor for ``bench/bench_load.py``: a minimal Flask app that inserts one row per
request into the study's database (SQLAlchemy Core, one transaction), served by the same gunicorn
settings. Its CPU ms per request is the anchor the HIT server's CPU ms per answer is compared with.

    B2F_STUDY_DB=sqlite:///x.sqlite3 gunicorn -w 4 -k gthread --threads 4 'floor_app:create_app()'
"""

from __future__ import annotations

import os
import secrets

from flask import Flask, jsonify, request
from sqlalchemy import (
    Column,
    DateTime,
    Integer,
    MetaData,
    String,
    Table,
    create_engine,
    func,
    insert,
)

METADATA = MetaData()
ROWS = Table("floor_rows", METADATA, Column("id", Integer, primary_key=True, autoincrement=True),
             Column("key", String(64), unique=True), Column("value", String(32)),
             Column("at", DateTime(timezone=True), server_default=func.now()))
_INSERT = insert(ROWS)


def create_table(url: str) -> None:
    """Create ``floor_rows`` (SQLite in WAL mode, as the study database) before the workers start."""
    engine = create_engine(url)
    if url.startswith("sqlite"):
        with engine.begin() as conn:
            conn.exec_driver_sql("PRAGMA journal_mode=WAL")
    METADATA.create_all(engine, checkfirst=True)
    engine.dispose()


def create_app() -> Flask:
    url = os.environ["B2F_STUDY_DB"]
    engine = create_engine(url, **({} if url.startswith("sqlite") else {"pool_size": 5, "max_overflow": 10}))
    app = Flask(__name__)  # the table exists already (bench_load.run_floor creates it, once)

    @app.post("/floor")
    def floor():  # noqa: ANN202 - Flask response
        body = request.get_json(silent=True) or {}
        with engine.begin() as conn:
            conn.execute(_INSERT, {"key": str(body.get("key") or secrets.token_hex(12)), "value": "x"})
        return jsonify({"ok": True}), 201

    return app
