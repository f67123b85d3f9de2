"""MTurk HITs with boto3 (``b2f study mturk create|status|approve|bonus|expire``, ``study.platforms.cli``).

The sandbox is the default; the live marketplace needs ``--live``. HITs are ExternalQuestions that
frame the study server. ``create`` takes every HIT setting from the package's
``study.platforms.mturk`` (the study file's ``[platforms.mturk]``: ``title``, ``description``,
``keywords``, ``assignments``, ``duration_minutes``, ``lifetime_hours``, ``auto_approval_hours``,
``reward`` and ``qualifications`` with ``approval_rate``, ``number_approved``, ``locale``); a
command-line flag overrides the file, and a key set in neither gets the default below.
Every money-moving call carries a deterministic ``UniqueRequestToken``, so a retried command never
creates a second HIT or pays a bonus twice. Approval reconciles the submitted assignments with the
study database first: bonuses are sent before approval, and assignments the database does not
know, that did not complete, or whose code does not match are **flagged, never rejected**.

A session the server ended after problem reports (``[presentation] end_after_problems``,
``study.server.endings``) is MTurk's counterpart of Prolific's ``problem_code``: the page submits
the HIT with its completion code and the marker ``outcome = problem`` (``MTURK_OUTCOME_FIELD``), and
``approve`` pays it in full (never rejects it) and lists it apart (``Reconciled.problems``).
"""

from __future__ import annotations

import hashlib
import logging
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from decimal import Decimal, InvalidOperation
from typing import Any
from xml.sax.saxutils import escape

from sqlalchemy import select
from sqlalchemy.orm import Session

from study.manifest.platform_settings import MturkSettings
from study.server.endings import MTURK_OUTCOME_FIELD, PROBLEMS
from study.server.lifecycle import Status
from study.server.models import Participant
from study.server.served_study import Package

log = logging.getLogger(__name__)
SANDBOX_ENDPOINT = "https://mturk-requester-sandbox.us-east-1.amazonaws.com"
LIVE_ENDPOINT = "https://mturk-requester.us-east-1.amazonaws.com"
SANDBOX_WORKER_URL = "https://workersandbox.mturk.com/mturk/preview?groupId="
LIVE_WORKER_URL = "https://worker.mturk.com/mturk/preview?groupId="
QUAL_APPROVAL_RATE = "000000000000000000L0"  # Worker_PercentAssignmentsApproved
QUAL_NUMBER_APPROVED = "00000000000000000040"  # Worker_NumberHITsApproved
QUAL_LOCALE = "00000000000000000071"  # Worker_Locale
_EQ_NS = "http://mechanicalturk.amazonaws.com/AWSMechanicalTurkDataSchemas/2006-07-14/ExternalQuestion.xsd"


def make_client(live: bool = False, **kwargs: Any):  # noqa: ANN201 - botocore client
    """A boto3 MTurk client for the sandbox (default) or, with ``live=True``, the marketplace."""
    import boto3  # lazy: boto3 is the optional [mturk] extra

    return boto3.client("mturk", region_name="us-east-1",
                        endpoint_url=LIVE_ENDPOINT if live else SANDBOX_ENDPOINT, **kwargs)


def external_question_xml(url: str, frame_height: int = 0) -> str:
    """The ExternalQuestion document framing ``url`` (MTurk appends the worker's ids)."""
    if not url.startswith("https://"):
        raise ValueError(f"external URL {url!r} must be https:// (MTurk frames only HTTPS)")
    return (f'<ExternalQuestion xmlns="{_EQ_NS}"><ExternalURL>{escape(url)}</ExternalURL>'
            f"<FrameHeight>{int(frame_height)}</FrameHeight></ExternalQuestion>")


def qualification_requirements(settings: dict[str, Any]) -> list[dict[str, Any]]:
    """MTurk QualificationRequirements from ``{"approval_rate", "number_approved", "locale"}``."""
    reqs: list[dict[str, Any]] = []
    unknown = set(settings) - {"approval_rate", "number_approved", "locale"}
    if unknown:
        raise ValueError(f"unknown MTurk qualification setting(s): {', '.join(sorted(unknown))}")
    if "approval_rate" in settings:
        reqs.append({"QualificationTypeId": QUAL_APPROVAL_RATE, "Comparator": "GreaterThanOrEqualTo",
                     "IntegerValues": [int(settings["approval_rate"])], "ActionsGuarded": "Accept"})
    if "number_approved" in settings:
        reqs.append({"QualificationTypeId": QUAL_NUMBER_APPROVED, "Comparator": "GreaterThanOrEqualTo",
                     "IntegerValues": [int(settings["number_approved"])], "ActionsGuarded": "Accept"})
    if "locale" in settings:
        locales = settings["locale"]
        locales = [locales] if isinstance(locales, str) else list(locales)
        reqs.append({"QualificationTypeId": QUAL_LOCALE, "Comparator": "In",
                     "LocaleValues": [{"Country": c} for c in locales], "ActionsGuarded": "Accept"})
    return reqs


def money(value: str | float) -> str:
    try:
        amount = Decimal(str(value))
    except InvalidOperation:
        raise ValueError(f"amount {value!r} is not a number of dollars") from None
    if amount <= 0 or amount != amount.quantize(Decimal("0.01")):
        raise ValueError(f"amount {value!r} must be positive with at most 2 decimals")
    return f"{amount:.2f}"


#: what a HIT gets when neither a flag nor ``[platforms.mturk]`` sets it
DEFAULT_ASSIGNMENTS = 10
DEFAULT_LIFETIME_HOURS = 72
DEFAULT_DURATION_MINUTES = 60
DEFAULT_AUTO_APPROVAL_HOURS = 72
DEFAULT_KEYWORDS = "video, animation, survey, rating"
DEFAULT_DESCRIPTION = "Watch short animations of two characters and say which looks more natural."


@dataclass(frozen=True)
class HitSpec:
    """What the command line asks for; ``None`` = the package's ``[platforms.mturk]`` value, else
    the default."""

    url: str
    max_assignments: int | None = None
    lifetime_s: int | None = None
    duration_s: int | None = None
    auto_approve_s: int | None = None
    reward: str | None = None
    batch: str = "1"  # part of the UniqueRequestToken: a new batch creates a new HIT


def mturk_settings(package: Package) -> MturkSettings | None:
    """The package's typed ``study.platforms.mturk`` (``None`` if the study has no MTurk table)."""
    raw = package.platforms.get("mturk")
    return None if raw is None else MturkSettings.from_manifest(raw)


def _seconds(flag_s: int | None, configured: int | None, unit_s: int, default: int) -> int:
    """The flag's seconds, else the study file's value (in ``unit_s``), else ``default`` units."""
    if flag_s is not None:
        return int(flag_s)
    return int((configured if configured is not None else default) * unit_s)


def hit_request(package: Package, spec: HitSpec) -> dict[str, Any]:
    """The ``create_hit`` arguments: each setting from the flag, else the study file, else the default."""
    s = mturk_settings(package) or MturkSettings(reward="")
    token = hashlib.sha256(f"{package.study_id}:{spec.url}:{spec.batch}".encode()).hexdigest()[:64]
    assignments = spec.max_assignments if spec.max_assignments is not None else s.assignments
    return {
        "MaxAssignments": int(assignments if assignments is not None else DEFAULT_ASSIGNMENTS),
        "LifetimeInSeconds": _seconds(spec.lifetime_s, s.lifetime_hours, 3600, DEFAULT_LIFETIME_HOURS),
        "AssignmentDurationInSeconds": _seconds(spec.duration_s, s.duration_minutes, 60, DEFAULT_DURATION_MINUTES),
        "AutoApprovalDelayInSeconds": _seconds(spec.auto_approve_s, s.auto_approval_hours, 3600,
                                               DEFAULT_AUTO_APPROVAL_HOURS),
        "Reward": money(spec.reward or s.reward),
        "Title": s.title or package.title,
        "Keywords": s.keywords or DEFAULT_KEYWORDS,
        "Description": s.description or DEFAULT_DESCRIPTION,
        "Question": external_question_xml(spec.url),
        "QualificationRequirements": qualification_requirements(s.qualifications.to_manifest()),
        "UniqueRequestToken": token,
        "RequesterAnnotation": package.study_id[:255],
    }


def create_hit(client, package: Package, spec: HitSpec) -> dict[str, Any]:  # noqa: ANN001
    """Create the HIT (:func:`hit_request`); returns MTurk's ``HIT`` record."""
    return client.create_hit(**hit_request(package, spec))["HIT"]


def submitted_assignments(client, hit_id: str) -> list[dict[str, Any]]:  # noqa: ANN001
    """Every assignment of the HIT in the Submitted state (all pages)."""
    out: list[dict[str, Any]] = []
    kwargs: dict[str, Any] = {"HITId": hit_id, "AssignmentStatuses": ["Submitted"], "MaxResults": 100}
    while True:
        page = client.list_assignments_for_hit(**kwargs)
        out += page.get("Assignments", [])
        if not page.get("NextToken") or not page.get("Assignments"):
            return out
        kwargs["NextToken"] = page["NextToken"]


@dataclass
class Reconciled:
    approvable: list[dict[str, Any]] = field(default_factory=list)  # assignment dicts
    flagged: list[tuple[dict[str, Any], str]] = field(default_factory=list)  # (assignment, why)
    #: the approvable assignments whose session the server ended after problem reports (paid)
    problems: list[dict[str, Any]] = field(default_factory=list)


def _answer(answer_xml: str, question: str) -> str | None:
    """The free-text answer to ``question`` in MTurk's QuestionFormAnswers XML (``None``: absent)."""
    m = re.search(rf"<QuestionIdentifier>{re.escape(question)}</QuestionIdentifier>\s*<FreeText>([^<]*)</FreeText>",
                  answer_xml or "")
    return m.group(1).strip() if m else None


def _answer_code(answer_xml: str) -> str | None:
    return _answer(answer_xml, "completion_code")


def _ended_for_problems(part: Participant) -> bool:
    return Status(part.status) == Status.ENDED and part.ended == PROBLEMS


def reconcile(session: Session, assignments: Sequence[dict[str, Any]], study: str | None = None) -> Reconciled:
    """Match submitted assignments with the database; mark matched ones SUBMITTED, flag the rest.

    Flags (never rejections): unknown assignment, another worker id, not completed on the server,
    a completion code that differs, a failed attention check (for the researcher to decide), a
    problem marker the server did not record. A session the server ended after problem reports is
    approvable (no penalty) and also listed in ``problems``.
    """
    out = Reconciled()
    for asg in assignments:
        part = session.scalar(select(Participant).where(Participant.platform == "mturk",
                                                        Participant.assignment_id == asg["AssignmentId"]))
        answer = asg.get("Answer", "")
        why = None
        if part is None or (study is not None and part.study != study):
            why = "unknown to the study database"
        elif part.worker.worker_id != asg["WorkerId"]:
            why = "submitted by another worker id than the one that took part"
        elif _answer(answer, MTURK_OUTCOME_FIELD) == "problem" and not _ended_for_problems(part):
            why = "submitted as ended after problem reports, which the server did not record"
        elif Status(part.status) < Status.COMPLETED and not _ended_for_problems(part):
            why = "submitted without completing the study on the server"
        elif _answer_code(answer) not in (None, part.completion_code):
            why = "completion code differs from the server's"
        elif part.catch_failed:
            why = "failed the attention check (decide by hand)"
        if part is not None and Status(part.status) == Status.COMPLETED:
            part.status = int(Status.SUBMITTED)
        if why is None:
            out.approvable.append(asg)
            if _ended_for_problems(part):
                out.problems.append(asg)
        else:
            out.flagged.append((asg, why))
            if part is not None:
                part.flagged = why
            log.warning("flagged assignment %s: %s", asg["AssignmentId"], why)
    session.commit()
    return out


def send_bonus(client, worker_id: str, assignment_id: str, amount: str, reason: str) -> None:  # noqa: ANN001
    """Pay a bonus once: the token is derived from the assignment, so a retry cannot pay twice."""
    client.send_bonus(WorkerId=worker_id, AssignmentId=assignment_id, BonusAmount=money(amount),
                      Reason=reason, UniqueRequestToken=f"bonus-{assignment_id}"[:64])


def approve(client, session: Session, hit_id: str, *, study: str | None = None,  # noqa: ANN001
            bonus: str | None = None, reason: str = "Thank you for your careful answers.") -> Reconciled:
    """Reconcile, then for every approvable assignment send the bonus (if any) and approve it.
    A session ended after problem reports is paid the same (its status stays ``ENDED``: its
    answers are incomplete and stay out of the analysis)."""
    result = reconcile(session, submitted_assignments(client, hit_id), study)
    problems = {a["AssignmentId"] for a in result.problems}
    for asg in result.approvable:
        if bonus:
            send_bonus(client, asg["WorkerId"], asg["AssignmentId"], bonus, reason)
        feedback = ("Thank you for reporting the problem; you are paid in full." if asg["AssignmentId"] in problems
                    else "Thank you for taking part.")
        client.approve_assignment(AssignmentId=asg["AssignmentId"], RequesterFeedback=feedback)
        part = session.scalar(select(Participant).where(Participant.platform == "mturk",
                                                        Participant.assignment_id == asg["AssignmentId"]))
        if part is not None and asg["AssignmentId"] not in problems:
            part.status = int(Status.CREDITED)
    session.commit()
    return result


def hit_status(client, hit_id: str) -> dict[str, Any]:  # noqa: ANN001
    hit = client.get_hit(HITId=hit_id)["HIT"]
    keys = ("HITId", "HITStatus", "HITReviewStatus", "MaxAssignments", "NumberOfAssignmentsPending",
            "NumberOfAssignmentsAvailable", "NumberOfAssignmentsCompleted", "Expiration")
    return {k: hit.get(k) for k in keys}


def expire(client, hit_id: str) -> None:  # noqa: ANN001
    """Stop new workers from accepting the HIT (MTurk's way: set the expiration in the past)."""
    client.update_expiration_for_hit(HITId=hit_id, ExpireAt=datetime(2015, 1, 1, tzinfo=timezone.utc))
