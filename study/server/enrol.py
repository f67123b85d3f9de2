"""Entry of a participant: parse the platform's ids, refuse what must be refused, allocate.

Refused with a clear message (and nothing written): malformed ids, unfilled Prolific placeholders,
an assignment/session id that arrives with another worker id (ids changed mid-session), a worker
who already took part in this study or in one of the listed other studies.

A participation starts when the device check passes. Before that an allocation is *provisional*
(status ``ALLOCATED``): it holds its slot only for ``CHECK_TIMEOUT_S``, a phone or tablet refusal
deletes it (:func:`refuse_device`, logged as a ``Refusal``), and the same worker entering with
new ids (a new MTurk assignment, a new Prolific session) replaces it instead of being refused as
"already taken part".
"""

from __future__ import annotations

import logging
import re
import secrets
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime, timedelta
from urllib.parse import urlsplit

from sqlalchemy import delete, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from study.manifest.plan import make_plan, participant_seed

from .assignment import add_round, release_slot, take_slot
from .errors import StudyError
from .lifecycle import Status
from .models import Event, Participant, Refusal, Worker, utcnow
from .served_study import Package

log = logging.getLogger(__name__)
PREVIEW_ASSIGNMENT = "ASSIGNMENT_ID_NOT_AVAILABLE"
_ID = re.compile(r"^[A-Za-z0-9_.:-]{1,128}$")
_PLACEHOLDER = re.compile(r"[{}%]")
_PHONE_UA = re.compile(r"Mobi|Android|iPhone|iPad|iPod|Windows Phone|Kindle|Silk", re.IGNORECASE)
_RETURN = {
    "mturk": "Please return this HIT on MTurk (the \u201cReturn\u201d button) so that it does not count "
             "against you; you are welcome to accept it again from a computer.",
    "prolific": "Please return the study on Prolific (the \u201cReturn\u201d button) so that your place "
                "is kept free; you are welcome to take part again from a computer.",
    "local": "Please open the link again on a computer.",
}


def is_phone(user_agent: str, mobile_hint: bool = False) -> bool:
    """A phone or tablet: the User-Agent says so, or the browser's mobile hint
    (``Sec-CH-UA-Mobile: ?1`` / ``navigator.userAgentData.mobile``)."""
    return bool(mobile_hint) or bool(_PHONE_UA.search(user_agent or ""))


def is_tablet(user_agent: str, touch: bool) -> bool:
    """An iPad in its default "desktop" mode: Safari on iPadOS sends a Macintosh User-Agent (no
    "iPad"), but a Mac has no touch screen, so Macintosh + touch is a tablet. The page reports
    ``touch`` (``ontouchstart`` or ``navigator.maxTouchPoints``) at the device check."""
    return bool(touch) and "Macintosh" in (user_agent or "")


def device_message(platform: str) -> str:
    """What a refused phone or tablet user reads: why, and what to do (return, come back)."""
    ret = _RETURN.get(platform, _RETURN["local"])
    return ("This study needs a computer (a desktop or laptop) with a large enough screen; it "
            f"cannot be done on a phone or tablet. Nothing was recorded. {ret}")


def is_provisional(participant: Participant) -> bool:
    """An allocation that never passed the device check (or a refused one): not a participation."""
    return Status(participant.status) in (Status.ALLOCATED, Status.REFUSED)


def _drop(session: Session, participant: Participant) -> None:
    """Delete a provisional allocation (and its few page events): its slot is free again."""
    release_slot(session, participant.id)
    session.execute(delete(Event).where(Event.participant_id == participant.id))
    session.delete(participant)
    session.flush()


@dataclass(frozen=True)
class EntryIds:
    platform: str  # mturk | prolific | local
    worker_id: str
    assignment_id: str
    hit_id: str | None = None
    turk_submit_to: str | None = None


def _check_id(name: str, value: str | None) -> str:
    if value is None or value == "":
        raise StudyError("missing_id", f"The link is missing {name}; please use the link from the platform.", 400)
    if _PLACEHOLDER.search(value):
        raise StudyError("placeholder_id", f"{name} is an unfilled placeholder ({value!r}); "
                         "please open the study from the platform, not a copied link.", 400)
    if not _ID.match(value):
        raise StudyError("invalid_id", f"{name} is not a valid id.", 400)
    return value


def parse_entry(args: Mapping[str, str], allowed_submit_hosts: Sequence[str]) -> EntryIds | None:
    """Read the entry query string; ``None`` means an MTurk preview (show the ad, write nothing).

    Raises
    ------
    StudyError : missing, malformed or placeholder ids; a ``turkSubmitTo`` outside the allowed hosts.
    """
    if "assignmentId" in args or "workerId" in args or "hitId" in args:
        assignment = args.get("assignmentId", "")
        if assignment == PREVIEW_ASSIGNMENT:
            return None
        submit_to = args.get("turkSubmitTo", "")
        parts = urlsplit(submit_to)
        if parts.scheme not in ("http", "https") or not parts.netloc:
            raise StudyError("invalid_id", "turkSubmitTo is missing or not a URL.", 400)
        if f"{parts.scheme}://{parts.netloc}" not in allowed_submit_hosts:
            raise StudyError("invalid_id", f"turkSubmitTo {parts.netloc!r} is not an MTurk host.", 400)
        return EntryIds("mturk", _check_id("workerId", args.get("workerId")),
                        _check_id("assignmentId", assignment), _check_id("hitId", args.get("hitId")),
                        f"{parts.scheme}://{parts.netloc}")
    if "PROLIFIC_PID" in args or "SESSION_ID" in args or "STUDY_ID" in args:
        return EntryIds("prolific", _check_id("PROLIFIC_PID", args.get("PROLIFIC_PID")),
                        _check_id("SESSION_ID", args.get("SESSION_ID")),
                        _check_id("STUDY_ID", args.get("STUDY_ID")))
    if "local" in args:
        name = _check_id("local", args.get("local"))
        return EntryIds("local", name, f"local-{name}")
    raise StudyError("missing_id", "This link has no participant ids; please use the link from the "
                     "platform or the local link you were given.", 400)


def _refusal_for_existing(session: Session, package: Package, ids: EntryIds,
                          worker: Worker | None) -> Participant | None:
    """The participant to resume for ``ids`` (whose worker row is ``worker``, ``None`` on a first
    entry), ``None`` for a new one; raise for a refusal.

    A provisional allocation of the same worker under other ids is deleted (it was never a
    participation), so a worker who was refused or never passed the device check can come back.
    """
    existing = session.scalar(select(Participant).where(
        Participant.platform == ids.platform, Participant.assignment_id == ids.assignment_id))
    if existing is not None:
        if (existing.worker.worker_id, existing.hit_id, existing.study) != (ids.worker_id, ids.hit_id, package.study_id):
            raise StudyError("ids_changed", "These ids do not match the ones this session started "
                             "with; ids cannot change mid-session.", 409)
        if Status(existing.status) != Status.REFUSED:
            return existing
        _drop(session, existing)
    if worker is None:
        return None
    studies = []
    for other in session.scalars(select(Participant).where(Participant.worker_pk == worker.id)).all():
        if not is_provisional(other):
            studies.append(other.study)
        elif other.study == package.study_id:
            _drop(session, other)
    if package.study_id in studies:
        raise StudyError("already_participated", "You have already taken part in this study; each "
                         "person can take part only once. Please return this task.", 403)
    listed = sorted(set(studies) & set(package.exclude_studies))
    if listed:
        raise StudyError("excluded_study", "You took part in a related study, so you cannot take "
                         "part in this one. Please return this task.", 403)
    return None


def refuse_device(session: Session, package: Package, reason: str, device: dict, *,
                  ids: EntryIds | None = None, participant: Participant | None = None) -> Refusal:
    """Log a refused device and free its slot: the provisional allocation of ``participant`` (or of
    ``ids``) is deleted. A participant past the device check keeps its participation."""
    worker_pk, pid = None, None
    if participant is None and ids is not None:
        participant = session.scalar(select(Participant).where(
            Participant.platform == ids.platform, Participant.assignment_id == ids.assignment_id,
            Participant.study == package.study_id))
    if participant is not None:
        worker_pk = participant.worker_pk
        if is_provisional(participant):
            pid = participant.id
            _drop(session, participant)
    elif ids is not None:
        worker = session.scalar(select(Worker).where(
            Worker.platform == ids.platform, Worker.worker_id == ids.worker_id))
        if worker is None:
            worker = Worker(platform=ids.platform, worker_id=ids.worker_id)
            session.add(worker)
            session.flush()
        worker_pk = worker.id
    refusal = Refusal(study=package.study_id, platform=ids.platform if ids else participant.platform,
                      worker_pk=worker_pk, participant_id=pid, reason=reason, device=device)
    session.add(refusal)
    try:
        session.commit()
    except IntegrityError:  # a concurrent first entry of the same worker: log it without the link
        session.rollback()
        session.add(Refusal(study=package.study_id, platform=refusal.platform, reason=reason, device=device))
        session.commit()
    log.info("refused a %s device (%s)", reason, pid or "at entry")
    return refusal


def enrol(session: Session, package: Package, ids: EntryIds, *, timeout: timedelta,
          check_timeout: timedelta | None = None, now: datetime | None = None,
          pilot: bool = False) -> tuple[Participant, bool]:
    """Find the participant of ``ids`` or allocate a new one; returns ``(participant, created)``.
    A new participant is flagged ``pilot`` when ``pilot`` is true (study.server.pilot).

    The checks read first (their own short transaction); the allocation is one write
    transaction: take the lowest free slot (study.server.assignment: concurrent entries skip
    each other's slots on PostgreSQL, and hold SQLite's write lock only this long), the worker row
    on a first entry, the participant, commit.
    """
    names = [e.name for e in package.experiments]
    for _attempt in range(8):
        now = now or utcnow()
        try:
            worker = session.scalar(select(Worker).where(Worker.platform == ids.platform,
                                                         Worker.worker_id == ids.worker_id))
            found = _refusal_for_existing(session, package, ids, worker)
            if found is not None:
                session.rollback()
                return found, False
            session.commit()  # ends the read transaction (keeps a dropped provisional allocation)
            pid = secrets.token_hex(16)
            experiment = take_slot(session, package.study_id, names, pid, now, timeout, check_timeout)
            if experiment is None:
                session.rollback()
                add_round(session, package.study_id, names)
                continue
            if worker is None:
                worker = Worker(platform=ids.platform, worker_id=ids.worker_id)
                session.add(worker)
                session.flush()
            seed = participant_seed(package.presentation.seed, pid)
            plan = [t.to_dict() for t in make_plan(package.presentation, package.experiment(experiment),
                                                    package.stimuli.values(), seed)]
            participant = Participant(
                id=pid, study=package.study_id, experiment=experiment, platform=ids.platform,
                worker_pk=worker.id, assignment_id=ids.assignment_id, hit_id=ids.hit_id,
                turk_submit_to=ids.turk_submit_to, status=int(Status.ALLOCATED), seed=seed,
                plan=plan, started_at=now, completion_code=secrets.token_hex(4).upper(),
                pilot=True if pilot else None)
            session.add(participant)
            session.commit()
            log.info("allocated participant %s to %s", pid, experiment)
            return participant, True
        except IntegrityError:
            session.rollback()  # a concurrent entry with the same ids or worker won: look again
        except StudyError:
            session.rollback()
            raise
    raise StudyError("busy", "The server is busy; please reload the page.", 503)
