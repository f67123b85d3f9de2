"""The study database to ``responses.csv`` in the analysis schema (``b2f study export``,
``study.server.cli``).

One row per answer, columns exactly :data:`COLUMNS` in order (docs/architecture.md, "Response
schema"). Worker ids leave the database only as salted hashes (the salt is stored with the data).
"""

from __future__ import annotations

import csv
import hashlib
import json
from collections.abc import Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import IO

from sqlalchemy import or_, select
from sqlalchemy.orm import Session

from contracts.files import atomic_open
from contracts.responses import COLUMNS
from study.server.db import make_engine, worker_hash_salt
from study.server.lifecycle import Status
from study.server.models import Answer, Event, Participant, Worker


def worker_hash(salt: str, platform: str, worker_id: str) -> str:
    """Salted SHA-256 of a platform worker id (16 hex digits)."""
    return hashlib.sha256(f"{salt}:{platform}:{worker_id}".encode()).hexdigest()[:16]


def _iso(t: datetime) -> str:
    t = t if t.tzinfo else t.replace(tzinfo=timezone.utc)
    return t.astimezone(timezone.utc).isoformat(timespec="milliseconds")


def _timing_flag(part: Participant) -> str:
    """``true`` (server-side timing evidence, study.server.timing), ``false``, or empty: not judged
    (the participant started before the server kept the trials' start time)."""
    if part.timing_flag is not None:
        return "true"
    return "" if part.trials_started_at is None else "false"


def _not_pilot():  # noqa: ANN202 - a SQLAlchemy clause
    return or_(Participant.pilot.is_(None), Participant.pilot.is_(False))


def export_rows(session: Session, study: str | None = None,
                include_pilot: bool = False) -> list[dict[str, object]]:
    """Every answer as a dict keyed by :data:`COLUMNS`, ordered by participant, trial, question;
    pilot participants (study.server.pilot) only with ``include_pilot``."""
    salt = worker_hash_salt(session)
    query = (select(Answer, Participant, Worker)
             .join(Participant, Answer.participant_id == Participant.id)
             .join(Worker, Participant.worker_pk == Worker.id)
             .order_by(Participant.started_at, Participant.id, Answer.trial, Answer.id))
    if study is not None:
        query = query.where(Participant.study == study)
    if not include_pilot:
        query = query.where(_not_pilot())
    rows = []
    for answer, part, worker in session.execute(query):
        trial = part.plan[answer.trial - 1]
        rows.append({
            "study": part.study, "experiment": part.experiment, "participant": part.id,
            "platform": part.platform, "worker_hash": worker_hash(salt, worker.platform, worker.worker_id),
            "trial": answer.trial, "kind": trial["kind"],
            "stimulus": trial["stimulus"], "clip": trial["clip"], "method_side": trial["method_side"],
            "baseline": trial["baseline"], "question": answer.question, "response": answer.response,
            "rt_ms": answer.rt_ms, "plays": answer.plays,
            "completed": str(Status(part.status) >= Status.COMPLETED).lower(),
            "answered_at": _iso(answer.answered_at),
            "timing_flag": _timing_flag(part),
        })
    return rows


#: the columns of the event file (``b2f study export --events``)
EVENT_COLUMNS = ("study", "participant", "platform", "trial", "type", "data", "at")


def export_events(session: Session, study: str | None = None,
                  include_pilot: bool = False) -> list[dict[str, object]]:
    """Every event (problem reports included: ``type`` ``problem``, ``data`` with its reason) as a
    dict keyed by :data:`EVENT_COLUMNS`; ``data`` is JSON."""
    query = (select(Event, Participant).join(Participant, Event.participant_id == Participant.id)
             .order_by(Participant.started_at, Participant.id, Event.id))
    if study is not None:
        query = query.where(Participant.study == study)
    if not include_pilot:
        query = query.where(_not_pilot())
    return [{"study": part.study, "participant": part.id, "platform": part.platform, "trial": ev.trial,
             "type": ev.type, "data": json.dumps(ev.data or {}, sort_keys=True), "at": _iso(ev.at)}
            for ev, part in session.execute(query)]


def _write_csv(fh: IO[str], columns: Sequence[str], rows: list[dict]) -> int:
    writer = csv.DictWriter(fh, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return len(rows)


def write_events(session: Session, fh: IO[str], study: str | None = None, include_pilot: bool = False) -> int:
    """Write the event CSV to an open text file; returns the number of events."""
    return _write_csv(fh, EVENT_COLUMNS, export_events(session, study, include_pilot))


def write_rows(session: Session, fh: IO[str], study: str | None = None, include_pilot: bool = False) -> int:
    """Write the CSV (header + rows) to an open text file; returns the number of rows."""
    return _write_csv(fh, COLUMNS, export_rows(session, study, include_pilot))


def export_responses(db_url: str, out: str | Path, study: str | None = None, *,
                     include_pilot: bool = False, events: str | Path | None = None) -> int:
    """Export the database at ``db_url`` to ``out`` (and the events to ``events``) atomically;
    returns the number of answers."""
    out = Path(out)
    engine = make_engine(db_url)
    try:
        with Session(engine) as session:
            with atomic_open(out, "w", encoding="utf-8", newline="") as fh:
                n = write_rows(session, fh, study, include_pilot)
            if events is not None:
                with atomic_open(Path(events), "w", encoding="utf-8", newline="") as fh:
                    write_events(session, fh, study, include_pilot)
    finally:
        engine.dispose()
    return n


def default_db_url(package_dir: str | Path) -> str:
    """The database ``b2f study serve DIR`` uses without ``--db``."""
    path = Path(package_dir).resolve() / "instance" / "study.sqlite3"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no study database (pass --db URL?)")
    return f"sqlite:///{path}"
