"""``b2f study init-db``: create the study database's tables (idempotent)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from .db import init_db, make_engine


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="b2f study init-db", description=__doc__.splitlines()[0])
    parser.add_argument("--db", required=True, help="database URL (sqlite:///path, postgresql+psycopg2://...)")
    args = parser.parse_args(argv)
    engine = make_engine(args.db)
    try:
        init_db(engine)
    finally:
        engine.dispose()
    print(f"tables ready in {engine.url.render_as_string(hide_password=True)}")
    return 0
