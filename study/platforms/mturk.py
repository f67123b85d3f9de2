"""``b2f study mturk create|status|approve|bonus|expire``: MTurk HITs with boto3.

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
"""

from __future__ import annotations

import argparse
import hashlib
import logging
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from decimal import Decimal, InvalidOperation
from pathlib import Path
from typing import Any
from xml.sax.saxutils import escape

from sqlalchemy import select
from sqlalchemy.orm import Session

from study.platforms.settings import MturkSettings
from study.server.lifecycle import Status
from study.server.models import Participant
from study.server.package import Package, load_package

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
    import boto3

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


def _money(value: str | float) -> str:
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
        "Reward": _money(spec.reward or s.reward),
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


def _answer_code(answer_xml: str) -> str | None:
    m = re.search(r"<QuestionIdentifier>completion_code</QuestionIdentifier>\s*<FreeText>([^<]*)</FreeText>",
                  answer_xml or "")
    return m.group(1).strip() if m else None


def reconcile(session: Session, assignments: Sequence[dict[str, Any]], study: str | None = None) -> Reconciled:
    """Match submitted assignments with the database; mark matched ones SUBMITTED, flag the rest.

    Flags (never rejections): unknown assignment, another worker id, not completed on the server,
    a completion code that differs, a failed attention check (for the researcher to decide).
    """
    out = Reconciled()
    for asg in assignments:
        part = session.scalar(select(Participant).where(Participant.platform == "mturk",
                                                        Participant.assignment_id == asg["AssignmentId"]))
        why = None
        if part is None or (study is not None and part.study != study):
            why = "unknown to the study database"
        elif part.worker.worker_id != asg["WorkerId"]:
            why = "submitted by another worker id than the one that took part"
        elif Status(part.status) < Status.COMPLETED:
            why = "submitted without completing the study on the server"
        elif _answer_code(asg.get("Answer", "")) not in (None, part.completion_code):
            why = "completion code differs from the server's"
        elif part.catch_failed:
            why = "failed the attention check (decide by hand)"
        if part is not None and Status(part.status) == Status.COMPLETED:
            part.status = int(Status.SUBMITTED)
        if why is None:
            out.approvable.append(asg)
        else:
            out.flagged.append((asg, why))
            if part is not None:
                part.flagged = why
            log.warning("flagged assignment %s: %s", asg["AssignmentId"], why)
    session.commit()
    return out


def send_bonus(client, worker_id: str, assignment_id: str, amount: str, reason: str) -> None:  # noqa: ANN001
    """Pay a bonus once: the token is derived from the assignment, so a retry cannot pay twice."""
    client.send_bonus(WorkerId=worker_id, AssignmentId=assignment_id, BonusAmount=_money(amount),
                      Reason=reason, UniqueRequestToken=f"bonus-{assignment_id}"[:64])


def approve(client, session: Session, hit_id: str, *, study: str | None = None,  # noqa: ANN001
            bonus: str | None = None, reason: str = "Thank you for your careful answers.") -> Reconciled:
    """Reconcile, then for every approvable assignment send the bonus (if any) and approve it."""
    result = reconcile(session, submitted_assignments(client, hit_id), study)
    for asg in result.approvable:
        if bonus:
            send_bonus(client, asg["WorkerId"], asg["AssignmentId"], bonus, reason)
        client.approve_assignment(AssignmentId=asg["AssignmentId"],
                                  RequesterFeedback="Thank you for taking part.")
        part = session.scalar(select(Participant).where(Participant.platform == "mturk",
                                                        Participant.assignment_id == asg["AssignmentId"]))
        if part is not None:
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


def _db_session(args: argparse.Namespace) -> Session:
    from study.server.db import make_engine
    from study.server.export import default_db_url

    url = args.db or default_db_url(args.package)
    return Session(make_engine(url))


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="b2f study mturk", description=__doc__.splitlines()[0])
    parser.add_argument("--live", action="store_true", help="use the live marketplace (default: sandbox)")
    sub = parser.add_subparsers(dest="action", required=True)
    c = sub.add_parser("create", help="create the HIT (ExternalQuestion)")
    c.add_argument("package")
    c.add_argument("--url", required=True, help="public https:// URL of the study server's entry page")
    c.add_argument("--max-assignments", type=int,
                   help=f"default: [platforms.mturk] assignments, else {DEFAULT_ASSIGNMENTS}")
    c.add_argument("--lifetime-hours", type=float,
                   help=f"default: [platforms.mturk] lifetime_hours, else {DEFAULT_LIFETIME_HOURS}")
    c.add_argument("--duration-minutes", type=float,
                   help=f"default: [platforms.mturk] duration_minutes, else {DEFAULT_DURATION_MINUTES}")
    c.add_argument("--reward", help="dollars (default: the package's platforms.mturk.reward)")
    c.add_argument("--batch", default="1", help="a new value creates a new HIT for the same URL")
    for name in ("status", "approve"):
        p = sub.add_parser(name, help=f"{name} a HIT's submitted assignments (reconciled with the DB)")
        p.add_argument("--hit-id", required=True)
        p.add_argument("package", nargs="?", help="package folder (its instance DB) if no --db")
        p.add_argument("--db", help="study database URL")
        p.add_argument("--study", help="study id to match (default: any)")
        if name == "approve":
            p.add_argument("--bonus", help="bonus in dollars for every approved assignment")
            p.add_argument("--reason", default="Thank you for your careful answers.")
    b = sub.add_parser("bonus", help="pay one bonus")
    b.add_argument("--worker-id", required=True)
    b.add_argument("--assignment-id", required=True)
    b.add_argument("--amount", required=True)
    b.add_argument("--reason", required=True)
    e = sub.add_parser("expire", help="expire a HIT now")
    e.add_argument("--hit-id", required=True)
    args = parser.parse_args(argv)
    client = make_client(live=args.live)
    where = "LIVE marketplace" if args.live else "sandbox"
    if args.action == "create":
        package = load_package(Path(args.package))
        hit = create_hit(client, package, HitSpec(
            url=args.url, max_assignments=args.max_assignments,
            lifetime_s=None if args.lifetime_hours is None else int(args.lifetime_hours * 3600),
            duration_s=None if args.duration_minutes is None else int(args.duration_minutes * 60),
            reward=args.reward, batch=args.batch))
        print(f"created HIT {hit['HITId']} on the {where}: "
              f"{(LIVE_WORKER_URL if args.live else SANDBOX_WORKER_URL)}{hit['HITGroupId']}")
    elif args.action in ("status", "approve"):
        if not args.db and not args.package:
            parser.error("give the package folder or --db")
        with _db_session(args) as session:
            if args.action == "status":
                print(hit_status(client, args.hit_id))
                result = reconcile(session, submitted_assignments(client, args.hit_id), args.study)
            else:
                result = approve(client, session, args.hit_id, study=args.study, bonus=args.bonus, reason=args.reason)
        print(f"{len(result.approvable)} assignment(s) {'approved' if args.action == 'approve' else 'approvable'}")
        for asg, why in result.flagged:
            print(f"FLAGGED {asg['AssignmentId']} (worker {asg['WorkerId']}): {why}")
    elif args.action == "bonus":
        send_bonus(client, args.worker_id, args.assignment_id, args.amount, args.reason)
        print(f"bonus of ${_money(args.amount)} sent to {args.worker_id} on the {where}")
    else:
        expire(client, args.hit_id)
        print(f"HIT {args.hit_id} expired on the {where}")
    return 0
