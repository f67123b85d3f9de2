"""Sessions the server ends early (status ``ENDED``, ``Participant.ended`` says why).

* ``failed_checks``: ``[catch] end_after_failures = N`` (the manifest's
  ``study.presentation.end_after_failures``): the N-th fully answered catch or instructed trial
  that fails the paper's rule (:func:`trial_failed`) ends the session; ``catch_failed`` is set, so
  ``b2f study mturk/prolific approve`` flags it like a completed participant who failed a check.
  Prolific participants are sent back with ``failed_check_code``.
* ``problems``: ``[presentation] end_after_problems = N``: the N-th ``problem`` event (the
  trial page's "Report a problem" button) ends the session without penalty: Prolific's
  ``problem_code``; on MTurk the HIT is submitted with ``outcome = problem``
  (:data:`MTURK_OUTCOME_FIELD`) and ``b2f study mturk approve`` pays it.
* ``expired``: ``[presentation] resume_hours = H`` (default 24): a session unfinished H hours
  after it started cannot be resumed; the returning participant sees the ended page.

An ended session holds no slot (``study.server.assignment``) and its answers stay in the database
(exported with ``completed = false``, so the analysis' ``incomplete`` rule leaves them out).
"""

from __future__ import annotations

from datetime import datetime, timedelta
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from .lifecycle import Status
from .models import Event, Participant, utcnow
from .served_study import Package
from .timing import aware

FAILED_CHECKS, PROBLEMS, EXPIRED = "failed_checks", "problems", "expired"
#: the answer field an MTurk HIT is submitted with beside ``completion_code``: how the session
#: ended, ``completed`` or ``problem`` (ended after problem reports; ``b2f study mturk approve``
#: pays it, study.platforms.mturk)
MTURK_OUTCOME_FIELD = "outcome"
CHECK_KINDS = ("catch", "instructed")


def trial_failed(package: Package, trial: dict[str, Any], got: dict[str, str]) -> bool:
    """Whether one check trial's answers fail (the rule of ``responses.catch_failed``): a step
    catch whose step side is rated more natural; an instructed catch with an unexpected answer."""
    stim = package.stimuli[trial["stimulus"]]
    if stim.kind == "catch":
        step_side = "b" if stim.method_side == "A" else "a"
        return got.get("naturalness") in (f"slightly_{step_side}", f"strongly_{step_side}")
    if stim.kind == "instructed":
        return any(got.get(q) != r for q, r in stim.expected.items())
    return False


def failed_check_trials(package: Package, participant: Participant,
                        held: dict[int, dict[str, str]]) -> list[int]:
    """Positions of the fully answered check trials that failed."""
    needed = set(package.question_ids)
    return [t["position"] for t in participant.plan
            if t["kind"] in CHECK_KINDS and set(held.get(t["position"], {})) == needed
            and trial_failed(package, t, held[t["position"]])]


def end(participant: Participant, reason: str, now: datetime | None = None) -> None:
    """Mark the session ended early (the caller commits)."""
    participant.status = int(Status.ENDED)
    participant.ended = reason
    participant.completed_at = now or utcnow()


def end_on_failures(package: Package, participant: Participant, held: dict[int, dict[str, str]]) -> bool:
    """End a started session that reached ``end_after_failures`` failed checks; True if it ended."""
    limit = package.presentation.end_after_failures
    if not limit or Status(participant.status) != Status.STARTED:
        return False
    if len(failed_check_trials(package, participant, held)) < limit:
        return False
    participant.catch_failed = True
    end(participant, FAILED_CHECKS)
    return True


def problem_count(session: Session, participant: Participant) -> int:
    return int(session.scalar(select(func.count()).select_from(Event).where(
        Event.participant_id == participant.id, Event.type == "problem")) or 0)


def end_on_problems(session: Session, package: Package, participant: Participant) -> bool:
    """End an unfinished session that reached ``end_after_problems`` reports; True if it ended."""
    limit = package.presentation.end_after_problems
    if not limit or not Status.CHECKED <= Status(participant.status) <= Status.STARTED:
        return False
    if problem_count(session, participant) < limit:
        return False
    end(participant, PROBLEMS)
    return True


def expire_if_stale(session: Session, package: Package, participant: Participant,
                    now: datetime | None = None) -> bool:
    """End (and commit) an unfinished session started more than ``resume_hours`` ago."""
    if not Status.ALLOCATED <= Status(participant.status) < Status.COMPLETED:
        return False
    now = now or utcnow()
    if now - aware(participant.started_at) <= timedelta(hours=package.presentation.resume_hours):
        return False
    end(participant, EXPIRED, now)
    session.commit()
    return True


def prolific_code(package: Package, participant: Participant) -> str | None:
    """The Prolific completion code an ended session is sent back with (``None``: none, the
    participant returns the study)."""
    settings = package.platforms.get("prolific", {})
    key = {FAILED_CHECKS: "failed_check_code", PROBLEMS: "problem_code"}.get(participant.ended or "")
    return settings.get(key) if key else None
