"""``b2f study init-db``: create the study database's tables, or upgrade an older database (idempotent).

An older database gets the columns added since it was created (``ALTER TABLE ... ADD COLUMN``,
nullable; see ``study.server.db``); nothing is dropped or rewritten.
"""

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
        added = init_db(engine)
    finally:
        engine.dispose()
    if added:
        print("upgraded: added columns " + ", ".join(added))
    print(f"tables ready in {engine.url.render_as_string(hide_password=True)}")
    return 0
