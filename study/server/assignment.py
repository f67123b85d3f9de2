"""Balanced experiment assignment over pre-made slots (psiTurk's least-filled condition, without
a lock every entry waits on).

A study's slots (``models.Slot``) are its allocation order: slot ``seq`` belongs to experiment
``seq % E``. An entry takes the lowest free slot in one statement,
``UPDATE slots ... WHERE id = (SELECT ... ORDER BY seq LIMIT 1 FOR UPDATE SKIP LOCKED) RETURNING``:
on PostgreSQL concurrent entries skip each other's locked slots instead of queueing on one row; on
SQLite the statement takes the database's write lock for the rest of a short transaction. Filled
slots are always (up to the in-flight ones) a prefix of the order plus a few re-taken ones, so the
experiments stay within one participant of each other. A slot is free while its holder does not
fill it (:func:`counts_toward_fill`, the rule; :func:`free_slot_clause`, the same rule in SQL).

The slot rule: a participant who passed the device check holds their slot for the resume window
(``[presentation] resume_hours``, default 24 h: the server passes it as ``timeout``), so one who
returns within the window always finds it theirs; the slot is freed earlier only by an explicit
end (declined consent, a refused device, a session ended by the server for failed checks or
problem reports: ``study.server.endings``), and never held once the window ended (the session is
then ``expired``). A provisional allocation, before the device check, holds it only for
``CHECK_TIMEOUT_S`` (15 min). Finished participants fill their slot for good.
"""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime, timedelta

from sqlalchemy import DateTime, and_, bindparam, false, func, insert, or_, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, aliased

from .lifecycle import Status
from .models import Participant, Slot

_TIME = DateTime(timezone=True)


def counts_toward_fill(status: Status, started_at: datetime, now: datetime,
                       timeout: timedelta, check_timeout: timedelta | None = None) -> bool:
    """A participant fills a slot when finished, or when in progress and started within ``timeout``
    (the resume window, boundary included: a session may be resumed exactly ``timeout`` after it
    started, ``study.server.endings.expire_if_stale``); one that has not passed the device check yet
    (``ALLOCATED``) only within ``check_timeout``."""
    status = Status(status)
    if status >= Status.COMPLETED:
        return True
    if status < Status.ALLOCATED:
        return False
    if status == Status.ALLOCATED and check_timeout is not None:
        timeout = min(timeout, check_timeout)
    return now - started_at <= timeout


def slot_experiment(seq: int, experiments: Sequence[str]) -> str:
    """The experiment slot ``seq`` belongs to (round-robin in manifest order)."""
    if not experiments:
        raise ValueError("no experiments to assign")
    return experiments[seq % len(experiments)]


def free_slot_clause(slot, holder):  # noqa: ANN001, ANN201 - SQLAlchemy entities and clause
    """SQL: ``slot`` is free given its outer-joined ``holder`` — unheld, or held by a participant
    who does not fill it (the negation of :func:`counts_toward_fill`), with the cut-offs
    ``:cutoff`` (now − timeout) and ``:check_cutoff`` (now − min(timeout, check timeout)) as
    parameters."""
    cutoff, check_cutoff = bindparam("cutoff", type_=_TIME), bindparam("check_cutoff", type_=_TIME)
    fills = or_(holder.status >= int(Status.COMPLETED),
                and_(holder.status > int(Status.ALLOCATED), holder.started_at >= cutoff),
                and_(holder.status == int(Status.ALLOCATED), holder.started_at >= check_cutoff))
    # a holder the query cannot see is *not* free: on PostgreSQL a slot taken by an entry that
    # committed after this statement's snapshot is re-checked on its new version, joined to a
    # participant row still invisible here (NULL) -- counting that as free would take the slot
    # twice. A deleted provisional holder releases its slot itself (release_slot).
    return or_(slot.participant_id.is_(None), ~fills)


def _take_statement():  # noqa: ANN202 - a SQLAlchemy statement
    """The one statement that takes the lowest free slot (built once: building costs more than running)."""
    inner, holder = aliased(Slot), aliased(Participant)
    lowest_free = (select(inner.id).outerjoin(holder, holder.id == inner.participant_id)
                   .where(inner.study == bindparam("slot_study"), inner.closed == false(),
                          inner.experiment.in_(bindparam("experiments", expanding=True)),
                          free_slot_clause(inner, holder))
                   .order_by(inner.seq).limit(1)
                   .with_for_update(of=inner, skip_locked=True))  # SQLite: no row locks, ignored
    return (update(Slot).where(Slot.id == lowest_free.scalar_subquery())
            .values(participant_id=bindparam("pid"), taken_at=bindparam("now", type_=_TIME))
            .returning(Slot.experiment))


_TAKE = _take_statement()


def take_slot(session: Session, study: str, experiments: Sequence[str], participant_id: str, now: datetime,
              timeout: timedelta, check_timeout: timedelta | None = None) -> str | None:
    """Give the lowest free slot of ``study`` (of one of ``experiments``: a rebuilt package's
    dropped experiment is skipped) to ``participant_id``, in the session's transaction; returns its
    experiment, ``None`` when every slot is filled (:func:`add_round`)."""
    check = min(timeout, check_timeout) if check_timeout is not None else timeout
    return session.execute(_TAKE, {"slot_study": study, "experiments": list(experiments), "pid": participant_id,
                                   "now": now, "cutoff": now - timeout, "check_cutoff": now - check}).scalar()


#: rounds of slots made at once when a study's slots run out (one write for this many entries)
ROUNDS_AT_ONCE = 16


def add_round(session: Session, study: str, experiments: Sequence[str], rounds: int = ROUNDS_AT_ONCE) -> None:
    """Append ``rounds`` rounds (one slot per experiment each) after the last slot and commit; a
    concurrent entry that appended them first makes this a no-op."""
    last = session.scalar(select(func.max(Slot.seq)).where(Slot.study == study))
    start = 0 if last is None else (last // len(experiments) + 1) * len(experiments)
    rows = [{"study": study, "seq": seq, "experiment": slot_experiment(seq, experiments)}
            for seq in range(start, start + rounds * len(experiments))]
    try:
        session.execute(insert(Slot), rows)
        session.commit()
    except IntegrityError:  # another entry made this round
        session.rollback()


def close_slot(session: Session, participant_id: str) -> None:
    """Close the slot of a participant who completed (in the session's transaction)."""
    session.execute(update(Slot).where(Slot.participant_id == participant_id).values(closed=True))


def release_slot(session: Session, participant_id: str) -> None:
    """Free the slot of a deleted provisional allocation (in the session's transaction)."""
    session.execute(update(Slot).where(Slot.participant_id == participant_id)
                    .values(participant_id=None, taken_at=None))
