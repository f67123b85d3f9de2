"""Recording viewing events: one (``POST /events``) or several in one request (``{"events": [...]}``,
and a trial's viewing carried by its answers, ``POST /answers``).

Every event is idempotent by its key: a retry is acknowledged with the stored event. An ``ended``
event of a trial says whether it was a full viewing (docs/participant_api.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from typing import Any, NamedTuple

from sqlalchemy import func, insert, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from .endings import end_on_problems
from .errors import StudyError
from .fields import (
    distinct_keys,
    idempotency_key,
    int_field,
    is_number,
    judge_timing,
    require_started,
)
from .lifecycle import Status
from .models import Answer, Event, Participant, utcnow
from .served_study import Package
from .timing import MIN_WALL_FRACTION, aware

EVENT_TYPES = ("play", "ended", "stall", "blur", "focus", "error", "practice", "video_failed", "viewport",
               "problem")
#: the longest ``data.reason`` of a ``problem`` event
MAX_PROBLEM_REASON = 300
#: a full viewing: this much of the timeline covered and wall time of at least
#: MIN_WALL_FRACTION (study.server.timing) of the duration (timer granularity)
MIN_COVERED = 0.9
#: the most events one request carries (a trial's plays, replays, stalls and its ended)
MAX_BATCH_EVENTS = 20
_INSERT_EVENT = insert(Event.__table__)  # plain Core: no ORM bulk-insert machinery


class StoredEvent(NamedTuple):
    """An event stored by :func:`record_events` (what a reply acknowledges)."""

    trial: int
    type: str
    full_view: bool
    idempotency_key: str


@dataclass(frozen=True)
class ViewRules:
    strict_timing: bool = True  # also check the server's own clock between play and ended


def _events_by_keys(session: Session, participant: Participant, keys: list[str]) -> dict[str, Event]:
    """The stored events of ``keys``; 409 if one is another participant's."""
    old = {e.idempotency_key: e for e in session.scalars(select(Event).where(Event.idempotency_key.in_(keys)))}
    if any(e.participant_id != participant.id for e in old.values()):
        raise StudyError("conflict", "This key was used by another request.", 409)
    return old


def _event_by_key(session: Session, participant: Participant, key: str) -> Event | None:
    """The stored event of ``key`` (``None`` if there is none); 409 if another participant's."""
    return _events_by_keys(session, participant, [key]).get(key)


def _event_row(participant: Participant, key: str, etype: str, trial: int, data: dict, full: bool,
               now: datetime) -> dict[str, Any]:
    """The INSERT parameters of a new event (a plain row: ORM objects cost more than the statement)."""
    return {"participant_id": participant.id, "trial": trial, "type": etype, "data": data,
            "full_view": bool(full), "idempotency_key": key, "at": now}


def _stored(row: dict[str, Any]) -> StoredEvent:
    return StoredEvent(row["trial"], row["type"], row["full_view"], row["idempotency_key"])


def _viewing_clock(session: Session, participant: Participant, trial: int, played_here: bool) -> datetime | None:
    """The server's time from which trial ``trial``'s viewing is dated: its first stored play; when
    the play comes in the same request as the ``ended`` (``played_here``), the time the trial became
    playable instead (the previous trial's last answer, else ``/start``)."""
    first_play = session.scalar(select(func.min(Event.at)).where(
        Event.participant_id == participant.id, Event.trial == trial, Event.type == "play"))
    if first_play is not None or not played_here:
        return first_play
    last_answer = session.scalar(select(func.max(Answer.answered_at)).where(
        Answer.participant_id == participant.id, Answer.trial < trial))
    return last_answer or participant.trials_started_at


def _full_view(session: Session, package: Package, participant: Participant, trial: int, data: dict,
               rules: ViewRules, now: datetime, played_here: bool = False) -> bool:
    """Whether an ``ended`` event of ``trial`` is a full viewing (docs/participant_api.md)."""
    require_started(participant)
    stim = package.stimuli[participant.plan[trial - 1]["stimulus"]]
    covered, wall_ms = data.get("covered"), data.get("wall_ms")
    if not is_number(covered, 0, 1) or not is_number(wall_ms, 0, float("inf")):
        raise StudyError("invalid_field", "an ended event needs data.covered (0-1) and data.wall_ms (>= 0).", 422)
    full = covered >= MIN_COVERED and wall_ms >= MIN_WALL_FRACTION * stim.duration_s * 1000
    if full and rules.strict_timing:
        since = _viewing_clock(session, participant, trial, played_here)
        full = since is not None and (
            (now - aware(since)).total_seconds() >= MIN_WALL_FRACTION * stim.duration_s - 0.25)
    if full:
        judge_timing(package, participant, "full viewing", trial, now)
    return full


def _parse(participant: Participant, payload: Any) -> tuple[str, str, int, dict]:
    """``(key, type, trial, data)`` of one event object; raises ``StudyError`` naming the field."""
    if not isinstance(payload, dict):
        raise StudyError("invalid_json", "An event must be a JSON object.", 400)
    key = idempotency_key(payload)
    etype = payload.get("type")
    if etype not in EVENT_TYPES:
        raise StudyError("invalid_field", f"type must be one of {', '.join(EVENT_TYPES)}.", 422)
    trial = int_field(payload, "trial", 0, len(participant.plan))
    data = payload.get("data") or {}
    if not isinstance(data, dict) or len(str(data)) > 2000:
        raise StudyError("invalid_field", "data must be a small JSON object.", 422)
    _check_data(data)
    return key, etype, trial, data


def _check_data(data: dict) -> None:
    """The typed members of ``data``, whatever the event (docs/openapi.yaml): ``covered`` a number
    0-1, ``wall_ms`` a number >= 0, ``reason`` a string of 1 to MAX_PROBLEM_REASON characters."""
    if "covered" in data and not is_number(data["covered"], 0, 1):
        raise StudyError("invalid_field", "data.covered must be a number from 0 to 1.", 422)
    if "wall_ms" in data and not is_number(data["wall_ms"], 0, float("inf")):
        raise StudyError("invalid_field", "data.wall_ms must be a number >= 0.", 422)
    reason = data.get("reason")
    if "reason" in data and not (isinstance(reason, str) and 1 <= len(reason) <= MAX_PROBLEM_REASON):
        raise StudyError("invalid_field", f"data.reason must be 1-{MAX_PROBLEM_REASON} characters.", 422)


def _closed(session: Session, participant: Participant, key: str) -> Event:
    """A retry of what ended the session is acknowledged with the stored event; else 409."""
    old = _event_by_key(session, participant, key)
    if old is not None:
        return old
    if Status(participant.status) == Status.ENDED:
        raise StudyError("session_ended", "This session has ended.", 409)
    raise StudyError("not_started", "This participation has ended.", 409)


def record_event(session: Session, package: Package, participant: Participant, payload: Any,
                 rules: ViewRules, now: datetime | None = None) -> tuple[Event | StoredEvent, bool]:
    """Store one viewing event; an ``ended`` event says whether it was a full viewing.

    A new key is inserted at once (the unique key settles retries and races); a retry is
    acknowledged with the stored event, even if the participant has moved on since.
    """
    if not isinstance(payload, dict):
        raise StudyError("invalid_json", "The body must be a JSON object.", 400)
    now = now or utcnow()
    key = idempotency_key(payload)
    if payload.get("type") in EVENT_TYPES and Status(participant.status) < Status.ALLOCATED:
        return _closed(session, participant, key), False
    key, etype, trial, data = _parse(participant, payload)
    if etype == "problem":
        reason = data.get("reason")  # its type and length: _check_data
        if not isinstance(reason, str) or not reason.strip():
            raise StudyError("invalid_field", f"a problem event needs data.reason (1-{MAX_PROBLEM_REASON} "
                             "characters).", 422)
        if not Status.CHECKED <= Status(participant.status) <= Status.STARTED:
            raise StudyError("not_started", "Problems are reported during the practice or the trials.", 409)
    full = False
    if etype == "ended" and trial > 0:
        try:
            full = _full_view(session, package, participant, trial, data, rules, now)
        except StudyError:
            old = _event_by_key(session, participant, key)  # a retry after the participant moved on
            if old is not None:
                return old, False
            raise
    row = _event_row(participant, key, etype, trial, data, full, now)
    try:  # a Core INSERT: the unit of work's flush costs more than the statement
        session.execute(_INSERT_EVENT, row)
        session.commit()
    except IntegrityError:  # the key is stored already: a retry (or another participant's key)
        session.rollback()
        old = _event_by_key(session, participant, key)
        if old is None:
            raise
        return old, False
    if etype == "problem" and end_on_problems(session, package, participant):
        session.commit()
    return _stored(row), True


def parse_events(participant: Participant, items: Any, trial: int | None = None) -> list[tuple[str, str, int, dict]]:
    """The events of a batch: 1 to :data:`MAX_BATCH_EVENTS` objects with distinct keys, no
    ``problem`` (a report is sent on its own), all of ``trial`` when given (a trial's viewing)."""
    if not isinstance(items, list) or not 1 <= len(items) <= MAX_BATCH_EVENTS:
        raise StudyError("invalid_field", f"events must be a list of 1 to {MAX_BATCH_EVENTS} events.", 422)
    parsed = [_parse(participant, item) for item in items]
    if any(etype == "problem" for _k, etype, _t, _d in parsed):
        raise StudyError("invalid_field", "a problem event is sent on its own, not in a list.", 422)
    if trial is not None and any(t != trial for _k, _e, t, _d in parsed):
        raise StudyError("invalid_field", "the events sent with a trial's answers must be of that trial.", 422)
    distinct_keys([k for k, _e, _t, _d in parsed])
    return parsed


def record_events(session: Session, package: Package, participant: Participant,
                  parsed: list[tuple[str, str, int, dict]], rules: ViewRules,
                  now: datetime | None = None, commit: bool = True) -> list[tuple[Event | StoredEvent, bool]]:
    """Store the events of one request (:func:`parse_events`) in order, in one transaction;
    ``(event, created)`` per item. An ``ended`` after a ``play`` of the same trial in the same
    list is dated from the time the trial became playable (:func:`_viewing_clock`).
    ``commit=False``: the events are inserted in the request's transaction, which must have done
    nothing else yet (a retry rolls it back) and which the caller commits with what follows."""
    now = now or utcnow()
    keys = [k for k, _e, _t, _d in parsed]
    held: dict[str, Event] = {}  # looked up only when needed: a first sending has none
    if Status(participant.status) < Status.ALLOCATED:
        held = _events_by_keys(session, participant, keys)
        if len(held) < len(keys):
            _closed(session, participant, next(k for k in keys if k not in held))
    for _attempt in range(3):
        new, played = [], set()
        for key, etype, trial, data in parsed:
            if etype == "play":
                played.add(trial)
            if key in held:
                continue
            full = etype == "ended" and trial > 0 and _full_view(
                session, package, participant, trial, data, rules, now, played_here=trial in played)
            new.append(_event_row(participant, key, etype, trial, data, full, now))
        try:
            if new:
                session.execute(_INSERT_EVENT, new)
            if commit:
                session.commit()
        except IntegrityError:  # some are stored already (a retry, or a concurrent copy): look them up
            session.rollback()
            held = _events_by_keys(session, participant, keys)
            continue
        made = {e["idempotency_key"]: _stored(e) for e in new}
        return [(made[k], True) if k in made else (held[k], False) for k in keys]
    raise StudyError("busy", "The server is busy; please send the events again.", 503)
