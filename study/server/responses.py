"""Recording what a participant does: viewing events, answers and completion.

Every value is validated here, on the server. Answers are idempotent: a retried request with the
same idempotency key (or the same content for the same trial and question) is acknowledged again
without a second row; the database's unique constraints settle races between processes.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from datetime import datetime, timezone
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from .errors import StudyError
from .lifecycle import Status, advance
from .models import Answer, Event, Participant, utcnow
from .package import Package

_KEY = re.compile(r"^[A-Za-z0-9_-]{8,64}$")
EVENT_TYPES = ("play", "ended", "stall", "blur", "focus", "error", "practice", "video_failed", "viewport")
MAX_RT_MS = 3_600_000
#: a full viewing: this much of the timeline covered ...
MIN_COVERED = 0.9
#: ... and wall time of at least this fraction of the duration (timer granularity)
MIN_WALL_FRACTION = 0.95


@dataclass(frozen=True)
class ViewRules:
    strict_timing: bool = True  # also check the server's own clock between play and ended


def _int(payload: dict, name: str, lo: int, hi: int) -> int:
    value = payload.get(name)
    if isinstance(value, bool) or not isinstance(value, int):
        raise StudyError("invalid_field", f"{name} must be an integer.", 422)
    if not lo <= value <= hi:
        raise StudyError("out_of_range", f"{name} must be between {lo} and {hi}.", 422)
    return value


def _key(payload: dict) -> str:
    key = payload.get("key")
    if not isinstance(key, str) or not _KEY.match(key):
        raise StudyError("invalid_field", "key must be 8-64 characters of A-Z a-z 0-9 _ -.", 422)
    return key


def _aware(t: datetime) -> datetime:
    return t if t.tzinfo else t.replace(tzinfo=timezone.utc)


def answered(session: Session, participant: Participant) -> dict[int, dict[str, str]]:
    """``trial -> {question: response}`` held for the participant."""
    out: dict[int, dict[str, str]] = {}
    for trial, question, response in session.execute(
            select(Answer.trial, Answer.question, Answer.response)
            .where(Answer.participant_id == participant.id)):
        out.setdefault(trial, {})[question] = response
    return out


def next_trial(package: Package, participant: Participant, held: dict[int, dict[str, str]]) -> int | None:
    """The first trial with an unanswered question (1-based), ``None`` when all are answered."""
    needed = set(package.question_ids)
    for trial in participant.plan:
        if set(held.get(trial["position"], {})) != needed:
            return trial["position"]
    return None


def _require_started(participant: Participant) -> None:
    status = Status(participant.status)
    if status >= Status.COMPLETED:
        raise StudyError("already_completed", "This study is already completed; answers are closed.", 409)
    if status != Status.STARTED:
        raise StudyError("not_started", "The trials have not started yet.", 409)


def record_event(session: Session, package: Package, participant: Participant, payload: Any,
                 rules: ViewRules, now: datetime | None = None) -> tuple[Event, bool]:
    """Store one viewing event; an ``ended`` event says whether it was a full viewing."""
    if not isinstance(payload, dict):
        raise StudyError("invalid_json", "The body must be a JSON object.", 400)
    now = now or utcnow()
    key = _key(payload)
    etype = payload.get("type")
    if etype not in EVENT_TYPES:
        raise StudyError("invalid_field", f"type must be one of {', '.join(EVENT_TYPES)}.", 422)
    if Status(participant.status) < Status.ALLOCATED:
        raise StudyError("not_started", "This participation has ended.", 409)
    trial = _int(payload, "trial", 0, len(participant.plan))
    data = payload.get("data") or {}
    if not isinstance(data, dict) or len(str(data)) > 2000:
        raise StudyError("invalid_field", "data must be a small JSON object.", 422)
    old = session.scalar(select(Event).where(Event.idempotency_key == key))
    if old is not None:
        if old.participant_id != participant.id:
            raise StudyError("conflict", "This key was used by another request.", 409)
        return old, False
    full = False
    if etype == "ended" and trial > 0:
        _require_started(participant)
        stim = package.stimuli[participant.plan[trial - 1]["stimulus"]]
        covered = data.get("covered")
        wall_ms = data.get("wall_ms")
        if not isinstance(covered, (int, float)) or not isinstance(wall_ms, (int, float)):
            raise StudyError("invalid_field", "an ended event needs data.covered and data.wall_ms.", 422)
        full = covered >= MIN_COVERED and wall_ms >= MIN_WALL_FRACTION * stim.duration_s * 1000
        if full and rules.strict_timing:
            first_play = session.scalar(select(func.min(Event.at)).where(
                Event.participant_id == participant.id, Event.trial == trial, Event.type == "play"))
            full = first_play is not None and (
                (now - _aware(first_play)).total_seconds() >= MIN_WALL_FRACTION * stim.duration_s - 0.25)
    event = Event(participant_id=participant.id, trial=trial, type=etype, data=data,
                  full_view=full, idempotency_key=key, at=now)
    session.add(event)
    try:
        session.commit()
    except IntegrityError:
        session.rollback()
        old = session.scalar(select(Event).where(Event.idempotency_key == key))
        if old is None or old.participant_id != participant.id:
            raise StudyError("conflict", "This key was used by another request.", 409) from None
        return old, False
    return event, True


def record_answer(session: Session, package: Package, participant: Participant, payload: Any,
                  now: datetime | None = None) -> tuple[Answer, bool]:
    """Validate and store one answer; returns ``(answer, created)`` (``created`` False for a retry).

    Raises
    ------
    StudyError : invalid or out-of-range values, a trial out of order or not fully viewed, an
        answer that contradicts one already held, a key reused for other content.
    """
    if not isinstance(payload, dict):
        raise StudyError("invalid_json", "The body must be a JSON object.", 400)
    now = now or utcnow()
    key = _key(payload)
    trial = _int(payload, "trial", 1, len(participant.plan))
    question = payload.get("question")
    if question not in package.question_ids:
        raise StudyError("unknown_question", f"question must be one of {', '.join(package.question_ids)}.", 422)
    response = payload.get("response")
    if response not in package.scale_values:
        raise StudyError("out_of_range", f"response must be one of {', '.join(package.scale_values)}.", 422)
    rt_ms = _int(payload, "rt_ms", 0, MAX_RT_MS)

    def same(old: Answer) -> tuple[Answer, bool]:
        if (old.participant_id, old.trial, old.question, old.response) != (participant.id, trial, question, response):
            raise StudyError("conflict", "This answer was already given differently; answers cannot be changed.", 409)
        return old, False

    old = session.scalar(select(Answer).where(Answer.idempotency_key == key))
    if old is not None:
        return same(old)
    old = session.scalar(select(Answer).where(Answer.participant_id == participant.id,
                                              Answer.trial == trial, Answer.question == question))
    if old is not None:
        return same(old)
    _require_started(participant)
    held = answered(session, participant)
    first_open = next_trial(package, participant, held)
    if first_open is not None and trial > first_open:
        raise StudyError("trial_order", f"Trial {first_open} must be answered before trial {trial}.", 409)
    viewed = session.scalar(select(func.count()).select_from(Event).where(
        Event.participant_id == participant.id, Event.trial == trial, Event.full_view.is_(True)))
    if not viewed:
        raise StudyError("not_viewed", "Please watch the whole video before answering.", 409)
    plays = session.scalar(select(func.count()).select_from(Event).where(
        Event.participant_id == participant.id, Event.trial == trial, Event.type == "play"))
    answer = Answer(participant_id=participant.id, trial=trial, question=question, response=response,
                    rt_ms=rt_ms, plays=max(1, int(plays or 0)), idempotency_key=key, answered_at=now)
    session.add(answer)
    try:
        session.commit()
    except IntegrityError:  # a concurrent duplicate in another process
        session.rollback()
        old = session.scalar(select(Answer).where(Answer.idempotency_key == key)) or session.scalar(
            select(Answer).where(Answer.participant_id == participant.id, Answer.trial == trial,
                                 Answer.question == question))
        if old is None:
            raise
        return same(old)
    return answer, True


def catch_failed(package: Package, participant: Participant, held: dict[int, dict[str, str]]) -> bool:
    """The paper's rule: in a step-motion catch, the step side rated more natural (slightly or
    strongly); an instructed catch fails when any expected answer differs."""
    for trial in participant.plan:
        stim = package.stimuli[trial["stimulus"]]
        got = held.get(trial["position"], {})
        if stim.kind == "catch":
            step_side = "b" if stim.method_side == "A" else "a"
            if got.get("naturalness") in (f"slightly_{step_side}", f"strongly_{step_side}"):
                return True
        elif stim.kind == "instructed":
            if any(got.get(q) != r for q, r in stim.expected.items()):
                return True
    return False


def complete(session: Session, package: Package, participant: Participant,
             now: datetime | None = None) -> Participant:
    """Mark the participant completed once the server holds every answer (idempotent)."""
    if Status(participant.status) >= Status.COMPLETED:
        return participant
    _require_started(participant)
    held = answered(session, participant)
    missing = next_trial(package, participant, held)
    if missing is not None:
        raise StudyError("incomplete", f"Trial {missing} is not fully answered yet.", 409)
    participant.catch_failed = catch_failed(package, participant, held)
    participant.status = int(advance(Status(participant.status), Status.COMPLETED))
    participant.completed_at = now or utcnow()
    session.commit()
    return participant
