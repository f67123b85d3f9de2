"""The crowd-platform commands: ``b2f study mturk`` (:func:`mturk_main`) and ``b2f study prolific``
(:func:`prolific_main`: the study URL and codes, or Prolific's API with ``create``, ``status``,
``approve``, ``bonus``, ``test-study``)."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from sqlalchemy.orm import Session

from study.platforms import mturk, prolific_api
from study.platforms.prolific import codes, study_url
from study.server.db import init_db, make_engine
from study.server.export import default_db_url
from study.server.served_study import load_package

#: the API commands of ``b2f study prolific``; without one, the URL and codes are printed
API_ACTIONS = ("create", "status", "approve", "bonus", "test-study")


# --- b2f study mturk -----------------------------------------------------------------------------
def _mturk_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="b2f study mturk",
                                     description="``b2f study mturk create|status|approve|bonus|expire``: MTurk HITs with boto3.")
    parser.add_argument("--live", action="store_true", help="use the live marketplace (default: sandbox)")
    sub = parser.add_subparsers(dest="action", required=True)
    c = sub.add_parser("create", help="create the HIT (ExternalQuestion)")
    c.add_argument("package")
    c.add_argument("--url", required=True, help="public https:// URL of the study server's entry page")
    c.add_argument("--max-assignments", type=int,
                   help=f"default: [platforms.mturk] assignments, else {mturk.DEFAULT_ASSIGNMENTS}")
    c.add_argument("--lifetime-hours", type=float,
                   help=f"default: [platforms.mturk] lifetime_hours, else {mturk.DEFAULT_LIFETIME_HOURS}")
    c.add_argument("--duration-minutes", type=float,
                   help=f"default: [platforms.mturk] duration_minutes, else {mturk.DEFAULT_DURATION_MINUTES}")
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
    return parser


def mturk_main(argv: Sequence[str] | None = None) -> int:
    """``b2f study mturk create|status|approve|bonus|expire``."""
    parser = _mturk_parser()
    args = parser.parse_args(argv)
    client = mturk.make_client(live=args.live)
    where = "LIVE marketplace" if args.live else "sandbox"
    if args.action == "create":
        package = load_package(Path(args.package))
        hit = mturk.create_hit(client, package, mturk.HitSpec(
            url=args.url, max_assignments=args.max_assignments,
            lifetime_s=None if args.lifetime_hours is None else int(args.lifetime_hours * 3600),
            duration_s=None if args.duration_minutes is None else int(args.duration_minutes * 60),
            reward=args.reward, batch=args.batch))
        print(f"created HIT {hit['HITId']} on the {where}: "
              f"{(mturk.LIVE_WORKER_URL if args.live else mturk.SANDBOX_WORKER_URL)}{hit['HITGroupId']}")
    elif args.action in ("status", "approve"):
        if not args.db and not args.package:
            parser.error("give the package folder or --db")
        _mturk_review(client, args)
    elif args.action == "bonus":
        mturk.send_bonus(client, args.worker_id, args.assignment_id, args.amount, args.reason)
        print(f"bonus of ${mturk.money(args.amount)} sent to {args.worker_id} on the {where}")
    else:
        mturk.expire(client, args.hit_id)
        print(f"HIT {args.hit_id} expired on the {where}")
    return 0


def _mturk_review(client: object, args: argparse.Namespace) -> None:
    """``status`` / ``approve``: the HIT's assignments reconciled with the study database."""
    with Session(make_engine(args.db or default_db_url(args.package))) as session:
        if args.action == "status":
            print(mturk.hit_status(client, args.hit_id))
            result = mturk.reconcile(session, mturk.submitted_assignments(client, args.hit_id), args.study)
        else:
            result = mturk.approve(client, session, args.hit_id, study=args.study, bonus=args.bonus,
                                   reason=args.reason)
    print(f"{len(result.approvable)} assignment(s) {'approved' if args.action == 'approve' else 'approvable'}")
    for asg in result.problems:
        print(f"PROBLEM {asg['AssignmentId']} (worker {asg['WorkerId']}): ended after problem reports, "
              f"{'paid' if args.action == 'approve' else 'will be paid'} in full (never rejected)")
    for asg, why in result.flagged:
        print(f"FLAGGED {asg['AssignmentId']} (worker {asg['WorkerId']}): {why}")


# --- b2f study prolific --------------------------------------------------------------------------
def prolific_main(argv: Sequence[str] | None = None) -> int:
    """``b2f study prolific DIR --url BASE`` (the study URL and codes) or an API command."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in API_ACTIONS:
        return _prolific_api_main(argv)
    parser = argparse.ArgumentParser(
        prog="b2f study prolific",
        description="``b2f study prolific DIR --url BASE``: print the study URL to paste into Prolific and the codes.")
    parser.add_argument("package")
    parser.add_argument("--url", required=True, help="public base URL of the study server")
    args = parser.parse_args(argv)
    found = codes(args.package)
    print(f"Study URL (paste into Prolific, 'I'll use URL parameters'):\n  {study_url(args.url)}")
    print(f"Completion code (completed):          {found['completion_code']}")
    print(f"Completion code (failed attention):   {found['failed_check_code']}")
    print("Set Prolific's completion option to 'redirect'; the server sends participants there.")
    return 0


def _prolific_api_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="b2f study prolific",
        description="``b2f study prolific create|status|approve|bonus|test-study``: Prolific through its API.")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--dry-run", action="store_true", help="print the writes instead of sending them")
    sub = parser.add_subparsers(dest="action", required=True)
    c = sub.add_parser("create", parents=[common], help="create a draft study from the package")
    c.add_argument("package")
    c.add_argument("--url", required=True, help="public https:// base URL of the study server")
    c.add_argument("--places", type=int, help=f"default: [platforms.prolific] places, else {prolific_api.DEFAULT_PLACES}")
    c.add_argument("--reward-cents", type=int, help="default: [platforms.prolific] reward_cents")
    c.add_argument("--minutes", type=int, help=f"default: [platforms.prolific] minutes, else {prolific_api.DEFAULT_MINUTES}")
    c.add_argument("--publish", action="store_true", help="publish it at once (default: a draft)")
    for name, text in (("status", "the study and its submissions (reconciled with the DB if given)"),
                       ("approve", "approve the submissions the database confirms; flag the rest"),
                       ("bonus", "pay bonuses from a CSV once (recorded in the study database)")):
        p = sub.add_parser(name, parents=[common], help=text)
        p.add_argument("study_id", help="the Prolific study id")
        p.add_argument("--package", help="package folder (its instance DB and settings)", required=name != "status")
        p.add_argument("--db", help="study database URL (default: the package's)")
        if name == "bonus":
            p.add_argument("--csv", required=True, help="participant_id,amount (amount in the study currency)")
            p.add_argument("--batch", default="1", help="a new value pays the same participants again")
            p.add_argument("--repay-unconfirmed", action="store_true",
                           help="pay again the bonuses whose pay call got no answer (check Prolific first)")
    t = sub.add_parser("test-study", parents=[common], help="Prolific's own test run of a draft study")
    t.add_argument("study_id")
    t.add_argument("--email", help="create a test participant with this email first")
    return parser


def _prolific_db(package_dir: str | None, db: str | None) -> Session:
    engine = make_engine(db or default_db_url(package_dir))
    init_db(engine)  # the ledger table of an older database
    return Session(engine)


def _prolific_api_main(argv: Sequence[str]) -> int:
    args = _prolific_api_parser().parse_args(argv)
    client = prolific_api.make_client(dry_run=args.dry_run)
    if args.action == "create":
        package = load_package(Path(args.package))
        study = prolific_api.create_study(client, package, args.url, publish=args.publish, places=args.places,
                                          reward_cents=args.reward_cents, minutes=args.minutes)
        if not args.dry_run:
            print(f"created Prolific study {study.get('id')} ({'published' if args.publish else 'draft'})")
    elif args.action == "test-study":
        found = prolific_api.test_study(client, args.study_id, args.email)
        if not args.dry_run:
            print(f"test study {found.get('study_id')}: {found.get('study_url')}"
                  + (f" (test participant {found['test_participant']})" if found.get("test_participant") else ""))
    elif args.action == "status":
        _prolific_status(client, args)
    elif args.action == "approve":
        with _prolific_db(args.package, args.db) as session:
            result = prolific_api.approve(client, session, load_package(args.package), args.study_id)
        print(f"{len(result.approvable)} submission(s) {'to approve' if args.dry_run else 'approved'}")
        _print_flagged(result.flagged)
    else:
        _prolific_bonus(client, args)
    return 0


def _print_flagged(flagged: list) -> None:
    for s, why in flagged:
        print(f"FLAGGED {s.get('id')} (participant {s.get('participant_id')}): {why}")


def _prolific_status(client: prolific_api.ProlificClient, args: argparse.Namespace) -> None:
    print(json.dumps(prolific_api.study_status(client, args.study_id), indent=2))
    if args.package or args.db:
        with _prolific_db(args.package, args.db) as session:
            result = prolific_api.reconcile(session, load_package(args.package), args.study_id,
                                            prolific_api.submissions(client, args.study_id))
        print(f"{len(result.approvable)} submission(s) approvable")
        _print_flagged(result.flagged)


def _prolific_bonus(client: prolific_api.ProlificClient, args: argparse.Namespace) -> None:
    rows = prolific_api.read_bonus_csv(args.csv)
    with _prolific_db(args.package, args.db) as session:
        result = prolific_api.pay_bonuses(client, session, load_package(args.package), args.study_id, rows,
                                          batch=args.batch, repay_unconfirmed=args.repay_unconfirmed)
    total = sum(c for _p, c in result.paid)
    print(f"{'would pay' if args.dry_run else 'paid'} {len(result.paid)} bonus(es), {total / 100:.2f} in all; "
          f"{len(result.already_paid)} already paid")
    for pid in result.unconfirmed:
        print(f"UNCONFIRMED {pid}: an earlier pay call got no answer; check Prolific (--repay-unconfirmed)")
    for pid in result.unknown:
        print(f"SKIPPED {pid}: not a participant of this study in the database")
