"""Database tables of the HIT server (SQLAlchemy 2 declarative).

Integrity lives in the database, not only in code:

* ``workers``: raw platform worker ids, in their own table, unique per (platform, worker id);
  exports carry only salted hashes of them.
* ``participants``: one per (study, worker) -- a worker can never take part twice in a study,
  whatever experiment -- and one per (platform, assignment/session id).
* ``answers``: unique per (participant, trial, question), and per idempotency key.
* ``refusals``: devices refused before any participation (no slot, not a participation).

Times (``events.at``, ``answers.answered_at``, ``participants.trials_started_at``) are the server's
own clock when the request was first received, never the page's.
"""

from __future__ import annotations

from datetime import datetime, timezone

from sqlalchemy import (
    JSON,
    Boolean,
    DateTime,
    ForeignKey,
    Index,
    Integer,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship


def utcnow() -> datetime:
    return datetime.now(timezone.utc)


class Base(DeclarativeBase):
    pass


class Setting(Base):
    """Key/value settings kept with the data (e.g. the salt of the worker hashes)."""

    __tablename__ = "settings"
    key: Mapped[str] = mapped_column(String(64), primary_key=True)
    value: Mapped[str] = mapped_column(Text)


class Slot(Base):
    """A place in a study's allocation order (study.server.assignment): slot ``seq`` belongs to
    experiment ``seq % E`` of the manifest's E experiments, so taking the lowest free slot keeps
    the experiments balanced. ``participant_id`` is its holder; a slot is free again when its holder
    stops filling it (never passed the device check in time, abandoned, declined, refused).
    Made 16 rounds (one slot per experiment each) at a time, as they run out."""

    __tablename__ = "slots"
    __table_args__ = (UniqueConstraint("study", "seq", name="uq_slot_study_seq"),
                      Index("ix_slot_open", "study", "closed", "seq"))
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    study: Mapped[str] = mapped_column(String(128))
    seq: Mapped[int] = mapped_column(Integer)
    experiment: Mapped[str] = mapped_column(String(128))
    # no foreign key: a provisional holder may be deleted (a refused phone), which frees the slot
    participant_id: Mapped[str | None] = mapped_column(String(32), nullable=True, index=True)
    taken_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    # the holder completed: the slot is never free again, and the free-slot search skips it (by
    # the index), so an entry's cost does not grow with the participants who finished
    closed: Mapped[bool] = mapped_column(Boolean, default=False)


class Worker(Base):
    __tablename__ = "workers"
    __table_args__ = (UniqueConstraint("platform", "worker_id", name="uq_worker_platform_id"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    platform: Mapped[str] = mapped_column(String(16))
    worker_id: Mapped[str] = mapped_column(String(128))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class Participant(Base):
    __tablename__ = "participants"
    __table_args__ = (
        UniqueConstraint("study", "worker_pk", name="uq_participant_study_worker"),
        UniqueConstraint("platform", "assignment_id", name="uq_participant_assignment"),
    )
    id: Mapped[str] = mapped_column(String(32), primary_key=True)  # opaque, random
    study: Mapped[str] = mapped_column(String(128), index=True)
    experiment: Mapped[str] = mapped_column(String(128))
    platform: Mapped[str] = mapped_column(String(16))
    worker_pk: Mapped[int] = mapped_column(ForeignKey("workers.id"))
    assignment_id: Mapped[str] = mapped_column(String(128))  # MTurk assignmentId / Prolific SESSION_ID
    hit_id: Mapped[str | None] = mapped_column(String(128), nullable=True)  # or Prolific STUDY_ID
    turk_submit_to: Mapped[str | None] = mapped_column(String(256), nullable=True)
    status: Mapped[int] = mapped_column(Integer, default=1)
    seed: Mapped[int] = mapped_column(Integer)
    plan: Mapped[list] = mapped_column(JSON)
    device: Mapped[dict | None] = mapped_column(JSON, nullable=True)
    catch_failed: Mapped[bool | None] = mapped_column(Boolean, nullable=True)
    completion_code: Mapped[str | None] = mapped_column(String(64), nullable=True)
    flagged: Mapped[str | None] = mapped_column(Text, nullable=True)
    started_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    consented_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    completed_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    # the server's receipt time of POST /start (the trials' clock, study.server.timing); added
    # after the first release: NULL for participants who started before it
    trials_started_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    # the first piece of timing evidence against the participant (study.server.timing), or NULL
    timing_flag: Mapped[str | None] = mapped_column(Text, nullable=True)
    # a pilot participant (b2f study serve --pilot, or a signed pilot link): kept, left out of export
    pilot: Mapped[bool | None] = mapped_column(Boolean, nullable=True)
    # why an ENDED session ended early (study.server.endings): failed_checks | problems | expired
    ended: Mapped[str | None] = mapped_column(String(32), nullable=True)
    worker: Mapped[Worker] = relationship()


class Refusal(Base):
    """A device refused before any participation (a phone or tablet): kept for the admin page.

    It holds no slot and is not a participation: the provisional allocation it replaced (if any,
    ``participant_id``) was deleted, and the same worker may come back on a computer.
    """

    __tablename__ = "refusals"
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    study: Mapped[str] = mapped_column(String(128), index=True)
    platform: Mapped[str] = mapped_column(String(16))
    worker_pk: Mapped[int | None] = mapped_column(ForeignKey("workers.id"), nullable=True)
    participant_id: Mapped[str | None] = mapped_column(String(32), nullable=True, index=True)
    reason: Mapped[str] = mapped_column(String(32))
    device: Mapped[dict | None] = mapped_column(JSON, nullable=True)
    at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class Answer(Base):
    __tablename__ = "answers"
    __table_args__ = (
        UniqueConstraint("participant_id", "trial", "question", name="uq_answer_trial_question"),
        UniqueConstraint("idempotency_key", name="uq_answer_idempotency_key"),
    )
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    participant_id: Mapped[str] = mapped_column(ForeignKey("participants.id"), index=True)
    trial: Mapped[int] = mapped_column(Integer)
    question: Mapped[str] = mapped_column(String(64))
    response: Mapped[str] = mapped_column(String(32))
    rt_ms: Mapped[int] = mapped_column(Integer)
    plays: Mapped[int] = mapped_column(Integer)
    idempotency_key: Mapped[str] = mapped_column(String(64))
    answered_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class Event(Base):
    """Viewing events: play, ended (a full viewing), stall, blur, focus, error, practice,
    video_failed (a video that could not be loaded after the page's retries), viewport, submit,
    problem (the participant reported a problem with the video, ``data.reason``)."""

    __tablename__ = "events"
    __table_args__ = (UniqueConstraint("idempotency_key", name="uq_event_idempotency_key"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    participant_id: Mapped[str] = mapped_column(ForeignKey("participants.id"), index=True)
    trial: Mapped[int] = mapped_column(Integer)  # 0 = practice / outside a trial
    type: Mapped[str] = mapped_column(String(16))
    data: Mapped[dict | None] = mapped_column(JSON, nullable=True)
    full_view: Mapped[bool] = mapped_column(Boolean, default=False)
    idempotency_key: Mapped[str] = mapped_column(String(64))
    at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class PlatformPayment(Base):
    """What ``b2f study prolific bonus`` paid (a ledger: Prolific's pay call is not idempotent).

    One row per (platform study, participant, batch). ``state``: ``paying`` (the pay call was sent),
    ``paid`` (Prolific acknowledged it), ``unconfirmed`` (no answer: it may have been paid, a rerun
    skips it unless told otherwise), ``failed`` (Prolific refused it: a rerun pays it).
    """

    __tablename__ = "platform_payments"
    __table_args__ = (UniqueConstraint("platform", "platform_study", "participant", "batch",
                                       name="uq_payment_participant_batch"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    platform: Mapped[str] = mapped_column(String(16))
    platform_study: Mapped[str] = mapped_column(String(128))
    participant: Mapped[str] = mapped_column(String(128))  # the platform's worker / participant id
    batch: Mapped[str] = mapped_column(String(64), default="1")
    amount_cents: Mapped[int] = mapped_column(Integer)
    state: Mapped[str] = mapped_column(String(16))
    bulk_id: Mapped[str | None] = mapped_column(String(128), nullable=True)
    updated_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
