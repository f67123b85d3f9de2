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

from sqlalchemy import and_, bindparam, case, func, insert, null, or_, select, union_all
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from .assignment import close_slot
from .endings import CHECK_KINDS, end_on_failures, end_on_problems
from .errors import StudyError
from .lifecycle import Status, advance
from .models import Answer, Event, Participant, utcnow
from .served_study import Package
from .timing import MIN_WALL_FRACTION, flag_text, too_fast, watch_floor_s

_KEY = re.compile(r"^[A-Za-z0-9_-]{8,64}$")
EVENT_TYPES = ("play", "ended", "stall", "blur", "focus", "error", "practice", "video_failed", "viewport",
               "problem")
#: the longest ``data.reason`` of a ``problem`` event
MAX_PROBLEM_REASON = 300
MAX_RT_MS = 3_600_000
#: a full viewing: this much of the timeline covered and wall time of at least
#: MIN_WALL_FRACTION (study.server.timing) of the duration (timer granularity)
MIN_COVERED = 0.9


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


def _number(value: Any, lo: float, hi: float) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and lo <= value <= hi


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


def _judge_timing(package: Package, participant: Participant, what: str, trial: int, now: datetime) -> None:
    """Flag the participant (first evidence only) if this receipt came too early (``timing``)."""
    if participant.timing_flag is not None or participant.trials_started_at is None:
        return
    floor = watch_floor_s(package, participant.plan, trial)
    if too_fast(participant.trials_started_at, now, floor):
        participant.timing_flag = flag_text(what, trial, participant.trials_started_at, now, floor)


_EVENT_COLUMNS = ("participant_id", "trial", "type", "data", "full_view", "idempotency_key", "at")
_ANSWER_COLUMNS = ("participant_id", "trial", "question", "response", "rt_ms", "plays", "idempotency_key",
                   "answered_at")
_INSERT_EVENT, _INSERT_ANSWER = insert(Event), insert(Answer)


def _row(obj: Event | Answer, columns: tuple[str, ...]) -> dict[str, Any]:
    """The INSERT parameters of a transient row object (it stays out of the session)."""
    return {c: getattr(obj, c) for c in columns}


def _require_started(participant: Participant) -> None:
    status = Status(participant.status)
    if status == Status.ENDED:
        raise StudyError("session_ended", "This session has ended; answers are closed.", 409)
    if status >= Status.COMPLETED:
        raise StudyError("already_completed", "This study is already completed; answers are closed.", 409)
    if status != Status.STARTED:
        raise StudyError("not_started", "The trials have not started yet.", 409)


def _event_by_key(session: Session, participant: Participant, key: str) -> Event | None:
    """The stored event of ``key`` (``None`` if there is none); 409 if another participant's."""
    old = session.scalar(select(Event).where(Event.idempotency_key == key))
    if old is not None and old.participant_id != participant.id:
        raise StudyError("conflict", "This key was used by another request.", 409)
    return old


def _full_view(session: Session, package: Package, participant: Participant, trial: int, data: dict,
               rules: ViewRules, now: datetime) -> bool:
    """Whether an ``ended`` event of ``trial`` is a full viewing (docs/participant_api.md)."""
    _require_started(participant)
    stim = package.stimuli[participant.plan[trial - 1]["stimulus"]]
    covered, wall_ms = data.get("covered"), data.get("wall_ms")
    if not _number(covered, 0, 1) or not _number(wall_ms, 0, float("inf")):
        raise StudyError("invalid_field", "an ended event needs data.covered (0-1) and data.wall_ms (>= 0).", 422)
    full = covered >= MIN_COVERED and wall_ms >= MIN_WALL_FRACTION * stim.duration_s * 1000
    if full and rules.strict_timing:
        first_play = session.scalar(select(func.min(Event.at)).where(
            Event.participant_id == participant.id, Event.trial == trial, Event.type == "play"))
        full = first_play is not None and (
            (now - _aware(first_play)).total_seconds() >= MIN_WALL_FRACTION * stim.duration_s - 0.25)
    if full:
        _judge_timing(package, participant, "full viewing", trial, now)
    return full


def record_event(session: Session, package: Package, participant: Participant, payload: Any,
                 rules: ViewRules, now: datetime | None = None) -> tuple[Event, bool]:
    """Store one viewing event; an ``ended`` event says whether it was a full viewing.

    A new key is inserted at once (the unique key settles retries and races); a retry is
    acknowledged with the stored event, even if the participant has moved on since.
    """
    if not isinstance(payload, dict):
        raise StudyError("invalid_json", "The body must be a JSON object.", 400)
    now = now or utcnow()
    key = _key(payload)
    etype = payload.get("type")
    if etype not in EVENT_TYPES:
        raise StudyError("invalid_field", f"type must be one of {', '.join(EVENT_TYPES)}.", 422)
    if Status(participant.status) < Status.ALLOCATED:
        old = _event_by_key(session, participant, key)  # a retry of what ended the session
        if old is not None:
            return old, False
        if Status(participant.status) == Status.ENDED:
            raise StudyError("session_ended", "This session has ended.", 409)
        raise StudyError("not_started", "This participation has ended.", 409)
    trial = _int(payload, "trial", 0, len(participant.plan))
    data = payload.get("data") or {}
    if not isinstance(data, dict) or len(str(data)) > 2000:
        raise StudyError("invalid_field", "data must be a small JSON object.", 422)
    if etype == "problem":
        reason = data.get("reason")
        if not isinstance(reason, str) or not reason.strip() or len(reason) > MAX_PROBLEM_REASON:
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
    event = Event(participant_id=participant.id, trial=trial, type=etype, data=data,
                  full_view=full, idempotency_key=key, at=now)
    try:  # a Core INSERT: the unit of work's flush costs more than the statement
        session.execute(_INSERT_EVENT, _row(event, _EVENT_COLUMNS))
        session.commit()
    except IntegrityError:  # the key is stored already: a retry (or another participant's key)
        session.rollback()
        old = _event_by_key(session, participant, key)
        if old is None:
            raise
        return old, False
    if etype == "problem" and end_on_problems(session, package, participant):
        session.commit()
    return event, True


def _held_upto_statement():  # noqa: ANN202 - a SQLAlchemy statement
    """The statement of :func:`_held_upto`, built once (building it costs more than running it)."""
    pid, trial, keys = bindparam("pid"), bindparam("trial"), bindparam("keys", expanding=True)
    held = (select(Answer.id, Answer.participant_id, Answer.trial, Answer.question, Answer.response,
                   Answer.idempotency_key, null().label("viewed"), null().label("plays"))
            .where(or_(Answer.idempotency_key.in_(keys),
                       and_(Answer.participant_id == pid, Answer.trial <= trial))))
    views = (select(null(), null(), null(), null(), null(), null(),
                    func.count(case((Event.full_view.is_(True), 1))), func.count(case((Event.type == "play", 1))))
             .where(Event.participant_id == pid, Event.trial == trial))
    return union_all(held, views)


_HELD_UPTO = _held_upto_statement()


def _held_upto(session: Session, participant: Participant, trial: int,
               keys: list[str]) -> tuple[list[Any], int, int]:
    """One statement (one round trip): the participant's answers of trials ``<= trial`` and any
    answer of ``keys``, plus the trial's full viewings and plays; returns ``(answers, viewed, plays)``."""
    rows = session.execute(_HELD_UPTO, {"pid": participant.id, "trial": trial, "keys": keys}).all()
    counts = next(r for r in rows if r.id is None)  # the aggregate row (exactly one)
    return [r for r in rows if r.id is not None], int(counts.viewed or 0), int(counts.plays or 0)


@dataclass(frozen=True)
class AnswerItem:
    """One validated answer of a request (the single form, or one item of a batch)."""

    trial: int
    question: str
    response: str
    rt_ms: int
    key: str

    def mine(self, participant: Participant) -> tuple:
        return participant.id, self.trial, self.question, self.response


def parse_answer(package: Package, participant: Participant, payload: Any) -> AnswerItem:
    """Validate one answer object (docs/participant_api.md); raises ``StudyError`` naming the field."""
    if not isinstance(payload, dict):
        raise StudyError("invalid_json", "An answer must be a JSON object.", 400)
    key = _key(payload)
    trial = _int(payload, "trial", 1, len(participant.plan))
    question = payload.get("question")
    if question not in package.question_ids:
        raise StudyError("unknown_question", f"question must be one of {', '.join(package.question_ids)}.", 422)
    response = payload.get("response")
    if response not in package.scale_values:
        raise StudyError("out_of_range", f"response must be one of {', '.join(package.scale_values)}.", 422)
    return AnswerItem(trial, question, response, _int(payload, "rt_ms", 0, MAX_RT_MS), key)


def parse_batch(package: Package, participant: Participant, payload: Any) -> list[AnswerItem]:
    """The items of a batch ``{"answers": [...]}``: 1 to one-per-question answers of one trial,
    distinct questions and keys."""
    items = payload.get("answers") if isinstance(payload, dict) else None
    if not isinstance(items, list) or not 1 <= len(items) <= len(package.question_ids):
        raise StudyError("invalid_field", f"answers must be a list of 1 to {len(package.question_ids)} "
                         "answers (one trial's).", 422)
    parsed = [parse_answer(package, participant, item) for item in items]
    if len({a.trial for a in parsed}) != 1:
        raise StudyError("invalid_field", "the answers of one request must all be of one trial.", 422)
    if len({a.question for a in parsed}) != len(parsed) or len({a.key for a in parsed}) != len(parsed):
        raise StudyError("invalid_field", "the answers of one request need distinct questions and keys.", 422)
    return parsed


def _held_match(rows: list[Any], key: str, mine: tuple) -> Any | None:
    """The held answer a new one repeats: the one of the same key, else the same trial+question."""
    return (next((r for r in rows if r.idempotency_key == key), None)
            or next((r for r in rows if (r.participant_id, r.trial, r.question) == mine[:3]), None))


def _trial_order(package: Package, participant: Participant, trial: int, rows: list[Any]) -> None:
    """409 ``trial_order`` unless every question of every earlier trial is answered."""
    held: dict[int, set[str]] = {}
    for row in rows:
        if row.participant_id == participant.id:
            held.setdefault(row.trial, set()).add(row.question)
    needed = set(package.question_ids)
    for t in participant.plan[: trial - 1]:
        if held.get(t["position"], set()) != needed:
            raise StudyError("trial_order", f"Trial {t['position']} must be answered before trial {trial}.", 409)


def _repeats(participant: Participant, items: list[AnswerItem], rows: list[Any]) -> list[Any | None]:
    """Per item the held answer it repeats (``None`` for a new one); 409 ``conflict`` when an item
    contradicts a held answer (another response, or its key used for other content)."""
    out = []
    for item in items:
        row = _held_match(rows, item.key, item.mine(participant))
        if row is not None and (row.participant_id, row.trial, row.question, row.response) != item.mine(participant):
            raise StudyError("conflict", "This answer was already given differently; answers cannot be changed.", 409)
        out.append(row)
    return out


def _store(session: Session, package: Package, participant: Participant, items: list[AnswerItem],
           now: datetime) -> list[tuple[Answer, bool]] | None:
    """One try at storing ``items`` (one trial) in one transaction; ``None`` when a concurrent
    request stored one of them first (the caller looks again)."""
    trial = items[0].trial
    rows, viewed, plays = _held_upto(session, participant, trial, [a.key for a in items])
    repeats = _repeats(participant, items, rows)
    new = [a for a, row in zip(items, repeats, strict=True) if row is None]
    stored = {}
    if new:
        _require_started(participant)
        _trial_order(package, participant, trial, rows)
        if not viewed:
            raise StudyError("not_viewed", "Please watch the whole video before answering.", 409)
        for a in new:
            stored[a.key] = Answer(participant_id=participant.id, trial=a.trial, question=a.question,
                                   response=a.response, rt_ms=a.rt_ms, plays=max(1, plays),
                                   idempotency_key=a.key, answered_at=now)
        _judge_timing(package, participant, "answer", trial, now)
        try:  # Core INSERTs (the unit of work's flush costs more than the statement)
            session.execute(_INSERT_ANSWER, [_row(a, _ANSWER_COLUMNS) for a in stored.values()])
            session.commit()
        except IntegrityError:  # a concurrent duplicate in another process
            session.rollback()
            return None
    return [(stored[a.key], True) if row is None else (session.get(Answer, row.id), False)
            for a, row in zip(items, repeats, strict=True)]


def record_answers(session: Session, package: Package, participant: Participant, items: list[AnswerItem],
                   now: datetime | None = None) -> list[tuple[Answer, bool]]:
    """Store the validated answers of one trial in one transaction; ``(answer, created)`` per item
    (``created`` False for a retry). All or nothing: an item that is refused refuses the request.

    Two statements on the way to new answers (besides loading the participant): what is held
    (:func:`_held_upto`) and the insert.

    Raises
    ------
    StudyError : a trial out of order or not fully viewed, an answer that contradicts one already
        held, a key reused for other content.
    """
    now = now or utcnow()
    for _attempt in range(3):
        result = _store(session, package, participant, items, now)
        if result is not None:
            break
    else:
        raise StudyError("busy", "The server is busy; please send the answers again.", 503)
    if (any(created for _a, created in result) and package.presentation.end_after_failures
            and participant.plan[items[0].trial - 1]["kind"] in CHECK_KINDS):
        if end_on_failures(package, participant, answered(session, participant)):
            session.commit()
    return result


def record_answer(session: Session, package: Package, participant: Participant, payload: Any,
                  now: datetime | None = None) -> tuple[Answer, bool]:
    """Validate and store one answer; returns ``(answer, created)`` (``created`` False for a retry).

    Raises
    ------
    StudyError : invalid or out-of-range values, and everything :func:`record_answers` refuses.
    """
    return record_answers(session, package, participant, [parse_answer(package, participant, payload)], now)[0]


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
    close_slot(session, participant.id)
    session.commit()
    return participant
