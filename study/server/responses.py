"""Recording a participant's answers and completion (viewing events: :mod:`study.server.viewing`).

Every value is validated here, on the server. Answers are idempotent: a retried request with the
same idempotency key (or the same content for the same trial and question) is acknowledged again
without a second row; the database's unique constraints settle races between processes.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from typing import Any, NamedTuple

from sqlalchemy import and_, bindparam, case, func, insert, null, or_, select, union_all
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from .assignment import close_slot
from .endings import CHECK_KINDS, end_on_failures
from .errors import StudyError
from .fields import idempotency_key, int_field, judge_timing, require_started
from .lifecycle import Status, advance
from .models import Answer, Event, Participant, utcnow
from .served_study import Package

MAX_RT_MS = 3_600_000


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


_INSERT_ANSWER = insert(Answer.__table__)  # plain Core: no ORM bulk-insert machinery


def _held_upto_statement():  # noqa: ANN202 - a SQLAlchemy statement
    """The statement of :func:`_held_upto`, built once (building it costs more than running it)."""
    pid, trial, keys = bindparam("pid"), bindparam("trial"), bindparam("keys", expanding=True)
    held = (select(Answer.id, Answer.participant_id, Answer.trial, Answer.question, Answer.response,
                   Answer.idempotency_key, null().label("viewed"), Answer.plays)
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
    answer of ``keys`` (with their ``plays``), plus the trial's full viewings and plays; returns
    ``(answers, viewed, plays)``."""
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
    key = idempotency_key(payload)
    trial = int_field(payload, "trial", 1, len(participant.plan))
    question = payload.get("question")
    if question not in package.question_ids:
        raise StudyError("unknown_question", f"question must be one of {', '.join(package.question_ids)}.", 422)
    response = payload.get("response")
    if response not in package.scale_values:
        raise StudyError("out_of_range", f"response must be one of {', '.join(package.scale_values)}.", 422)
    return AnswerItem(trial, question, response, int_field(payload, "rt_ms", 0, MAX_RT_MS), key)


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


class StoredAnswer(NamedTuple):
    """An answer as the database holds it (what a reply acknowledges)."""

    trial: int
    question: str
    response: str
    plays: int


def _store(session: Session, package: Package, participant: Participant, items: list[AnswerItem],
           now: datetime) -> list[tuple[StoredAnswer, bool]] | None:
    """One try at storing ``items`` (one trial) in one transaction; ``None`` when a concurrent
    request stored one of them first (the caller looks again)."""
    trial = items[0].trial
    rows, viewed, plays = _held_upto(session, participant, trial, [a.key for a in items])
    repeats = _repeats(participant, items, rows)
    new = [a for a, row in zip(items, repeats, strict=True) if row is None]
    stored = {}
    if new:
        require_started(participant)
        _trial_order(package, participant, trial, rows)
        if not viewed:
            raise StudyError("not_viewed", "Please watch the whole video before answering.", 409)
        stored = {a.key: StoredAnswer(a.trial, a.question, a.response, max(1, plays)) for a in new}
        judge_timing(package, participant, "answer", trial, now)
        try:  # Core INSERTs of plain rows (ORM objects and the unit of work cost more than the statement)
            session.execute(_INSERT_ANSWER, [
                {"participant_id": participant.id, "trial": a.trial, "question": a.question, "response": a.response,
                 "rt_ms": a.rt_ms, "plays": stored[a.key].plays, "idempotency_key": a.key, "answered_at": now}
                for a in new])
            session.commit()
        except IntegrityError:  # a concurrent duplicate in another process
            session.rollback()
            return None
    return [(stored[a.key], True) if row is None
            else (StoredAnswer(row.trial, row.question, row.response, row.plays), False)
            for a, row in zip(items, repeats, strict=True)]


def record_answers(session: Session, package: Package, participant: Participant, items: list[AnswerItem],
                   now: datetime | None = None) -> list[tuple[StoredAnswer, bool]]:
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
                  now: datetime | None = None) -> tuple[StoredAnswer, bool]:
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
    require_started(participant)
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
