"""Prolific through its API (``b2f study prolific create|status|approve|bonus|test-study``,
``study.platforms.cli``).

The token comes from ``PROLIFIC_TOKEN``, the base URL from ``PROLIFIC_API_URL`` (default
:data:`DEFAULT_API_URL`). Reads and idempotent calls are retried on a dropped connection, 429 and
5xx (``PROLIFIC_RETRIES`` tries, backoff ``PROLIFIC_BACKOFF_S`` doubling); calls that create or pay
something are sent once. ``--dry-run`` prints every write instead of sending it (reads still go
out when a token is set).

* ``create`` sends a draft study built from the package and ``[platforms.prolific]`` (flags win).
* ``approve`` reconciles the submissions awaiting review with the study database, as MTurk's
  approve does: only a submission the database holds, of the same participant, completed on the
  server with the code it was given (or ended after problem reports: no penalty) is approved;
  every other one is flagged for review by hand, never rejected.
* ``bonus`` pays a CSV of ``participant_id,amount`` once: each payment is written to the study
  database's ``platform_payments`` ledger before Prolific's (non-idempotent) pay call, so a rerun
  pays nobody twice. A pay call without an answer is ``unconfirmed``: a rerun skips it unless
  ``--repay-unconfirmed`` (after checking on Prolific that it was not paid).
"""

from __future__ import annotations

import csv
import json
import logging
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from decimal import Decimal, InvalidOperation
from pathlib import Path
from typing import Any

import requests
from sqlalchemy import select
from sqlalchemy.orm import Session

from study.manifest.platform_settings import PlatformSettings, ProlificSettings
from study.platforms.prolific import codes, study_url
from study.server.endings import FAILED_CHECKS, PROBLEMS
from study.server.lifecycle import Status
from study.server.models import Participant, PlatformPayment, Worker, utcnow
from study.server.served_study import Package

log = logging.getLogger(__name__)
DEFAULT_API_URL = "https://api.prolific.com"
#: what a study gets when neither a flag nor ``[platforms.prolific]`` sets it
DEFAULT_PLACES = 10
DEFAULT_MINUTES = 15
DEFAULT_DESCRIPTION = "Watch short animations of two characters and say which looks more natural."
AWAITING_REVIEW = "AWAITING REVIEW"


class ProlificError(ValueError):
    """A refused or failed API call (one line: method, path, HTTP status, Prolific's message)."""

    def __init__(self, message: str, status: int | None = None) -> None:
        super().__init__(message)
        self.status = status


@dataclass
class ProlificClient:
    """A small client of Prolific's REST API (``requests``)."""

    base_url: str = DEFAULT_API_URL
    token: str | None = None
    retries: int = 3
    backoff_s: float = 1.0
    dry_run: bool = False
    timeout_s: float = 30.0
    echo: Callable[[str], None] = print
    sent: list[tuple[str, str, Any]] = field(default_factory=list)  # what went out (or was printed)

    def request(self, method: str, path: str, body: Any = None, *, retry: bool = True) -> Any:
        """Send one call; returns the JSON answer (``{}`` for an empty one or a dry run's write).

        Raises
        ------
        ProlificError : no token, a 4xx, or a 5xx / dropped connection after the last try.
        """
        url = self.base_url.rstrip("/") + path
        write = method != "GET"
        if self.dry_run and (write or not self.token):
            self.sent.append((method, path, body))
            self.echo(f"DRY RUN {method} {url}" + (f"\n{json.dumps(body, indent=2)}" if body is not None else ""))
            return {}
        if not self.token:
            raise ProlificError("PROLIFIC_TOKEN is not set: create an API token in Prolific's settings "
                                "and export PROLIFIC_TOKEN=...")
        headers = {"Authorization": f"Token {self.token}", "Accept": "application/json"}
        tries = max(1, self.retries) if retry else 1
        for attempt in range(tries):
            self.sent.append((method, path, body))
            try:
                resp = requests.request(method, url, json=body, headers=headers, timeout=self.timeout_s)
            except requests.RequestException as exc:
                problem, status = f"no answer ({type(exc).__name__})", None
            else:
                if resp.status_code < 400:
                    return resp.json() if resp.content else {}
                problem, status = f"HTTP {resp.status_code}: {_detail(resp)}", resp.status_code
                if status < 500 and status != 429:
                    break
            if attempt + 1 < tries:
                log.warning("Prolific %s %s: %s; retrying", method, path, problem)
                time.sleep(self.backoff_s * 2 ** attempt)
        raise ProlificError(f"Prolific API {method} {path}: {problem}", status)


def _detail(resp: Any) -> str:
    try:
        body = resp.json()
    except ValueError:
        return resp.text[:200].replace("\n", " ") or resp.reason
    if isinstance(body, dict):
        body = body.get("error", body.get("detail", body))
    return json.dumps(body)[:200]


def make_client(dry_run: bool = False) -> ProlificClient:
    """A client from the environment (``PROLIFIC_TOKEN``, ``PROLIFIC_API_URL``, ``PROLIFIC_RETRIES``,
    ``PROLIFIC_BACKOFF_S``)."""
    return ProlificClient(base_url=os.environ.get("PROLIFIC_API_URL") or DEFAULT_API_URL,
                          token=os.environ.get("PROLIFIC_TOKEN") or None,
                          retries=int(os.environ.get("PROLIFIC_RETRIES", "3")),
                          backoff_s=float(os.environ.get("PROLIFIC_BACKOFF_S", "1")), dry_run=dry_run)


def prolific_settings(package: Package) -> ProlificSettings:
    """The package's typed ``study.platforms.prolific``; raises naming the manifest if absent."""
    settings = PlatformSettings.from_manifest(package.platforms).prolific
    if settings is None:
        raise ValueError(f"{package.root / 'manifest.json'}: study.platforms.prolific is missing "
                         "(add [platforms.prolific] to the study TOML and rebuild)")
    return settings


def study_request(package: Package, base_url: str, *, places: int | None = None, reward_cents: int | None = None,
                  minutes: int | None = None) -> dict[str, Any]:
    """The body of ``POST /api/v1/studies/``: each setting from the flag, else the study file,
    else the default (the reward has none: it must be given)."""
    s = prolific_settings(package)
    found = codes(package.root)  # both codes, or a one-line error naming the manifest
    reward = reward_cents if reward_cents is not None else s.reward_cents
    if reward is None:
        raise ValueError(f"{package.root / 'manifest.json'}: study.platforms.prolific.reward_cents is not set; "
                         "pass --reward-cents C")
    for name, value in (("--places", places), ("--reward-cents", reward), ("--minutes", minutes)):
        if value is not None and value < 1:
            raise ValueError(f"{name} must be >= 1, got {value}")
    review = [{"action": "MANUALLY_REVIEW"}]  # b2f study prolific approve decides
    completion_codes = [
        {"code": found["completion_code"], "code_type": "COMPLETED", "actions": review},
        {"code": found["failed_check_code"], "code_type": "FAILED_ATTENTION_CHECK", "actions": review},
    ]
    if s.problem_code:
        completion_codes.append({"code": s.problem_code, "code_type": "OTHER", "actions": review})
    filters = [dict(f) for f in (s.filters or [])]
    if s.block_studies:
        filters.append({"filter_id": "previous_studies", "selected_values": list(s.block_studies)})
    return {
        "name": s.name or package.title,
        "internal_name": package.study_id,
        "description": s.description or DEFAULT_DESCRIPTION,
        "external_study_url": study_url(base_url),
        "prolific_id_option": "url_parameters",
        "completion_codes": completion_codes,
        "device_compatibility": ["desktop"],
        "peripheral_requirements": [],
        "total_available_places": int(places or s.places or DEFAULT_PLACES),
        "reward": int(reward),
        "estimated_completion_time": int(minutes or s.minutes or DEFAULT_MINUTES),
        "filters": filters,
    }


def create_study(client: ProlificClient, package: Package, base_url: str, *, publish: bool = False,
                 **flags: int | None) -> dict[str, Any]:
    """Create the draft (sent once: a retry would make a second draft); publish it if asked."""
    study = client.request("POST", "/api/v1/studies/", study_request(package, base_url, **flags), retry=False)
    if publish:
        client.request("POST", f"/api/v1/studies/{study.get('id', 'DRY-RUN')}/transition/",
                       {"action": "PUBLISH"}, retry=False)
    return study


def submissions(client: ProlificClient, study_id: str) -> list[dict[str, Any]]:
    """Every submission of the study (all pages)."""
    out: list[dict[str, Any]] = []
    path: str | None = f"/api/v1/studies/{study_id}/submissions/"
    while path:
        page = client.request("GET", path)
        out += page.get("results", [])
        nxt = ((page.get("_links") or {}).get("next") or {}).get("href")
        path = nxt[len(client.base_url.rstrip("/")):] if nxt and nxt.startswith(client.base_url.rstrip("/")) else None
    return out


@dataclass
class Reconciled:
    approvable: list[dict[str, Any]] = field(default_factory=list)  # submissions
    flagged: list[tuple[dict[str, Any], str]] = field(default_factory=list)  # (submission, why)


def expected_code(package: Package, part: Participant) -> str | None:
    """The completion code the server sent this participant back with."""
    s = package.platforms.get("prolific", {})
    if part.ended == PROBLEMS:
        return s.get("problem_code")
    if part.ended == FAILED_CHECKS or part.catch_failed:
        return s.get("failed_check_code")
    return s.get("completion_code")


def reconcile(session: Session, package: Package, study_id: str, subs: Sequence[dict[str, Any]]) -> Reconciled:
    """Match the submissions awaiting review with the database; flag (never reject) the rest.

    Flags: unknown to the database (or another study), another participant id, a pilot, not
    completed on the server, a code that differs, a failed attention check (decide by hand).
    A session the server ended after problem reports is approvable (no penalty).
    """
    out = Reconciled()
    for sub in subs:
        if sub.get("status") != AWAITING_REVIEW:
            continue
        part = session.scalar(select(Participant).where(Participant.platform == "prolific",
                                                        Participant.assignment_id == sub.get("id")))
        why = None
        if part is None or part.study != package.study_id or part.hit_id != study_id:
            why = "unknown to the study database"
        elif part.worker.worker_id != sub.get("participant_id"):
            why = "submitted by another participant id than the one that took part"
        elif part.pilot:
            why = "a pilot participant (decide by hand)"
        elif Status(part.status) < Status.COMPLETED and part.ended != PROBLEMS:
            why = ("ended early after failed attention checks (decide by hand)" if part.ended == FAILED_CHECKS
                   else "submitted without completing the study on the server")
        elif sub.get("study_code") not in (None, "", expected_code(package, part)):
            why = "completion code differs from the server's"
        elif part.catch_failed:
            why = "failed the attention check (decide by hand)"
        if part is not None and Status(part.status) == Status.COMPLETED and why != "unknown to the study database":
            part.status = int(Status.SUBMITTED)
        if why is None:
            out.approvable.append(sub)
        else:
            out.flagged.append((sub, why))
            if part is not None and why != "unknown to the study database":
                part.flagged = why
            log.warning("flagged submission %s: %s", sub.get("id"), why)
    session.commit()
    return out


def approve(client: ProlificClient, session: Session, package: Package, study_id: str) -> Reconciled:
    """Reconcile, then approve every approvable submission (marked ``CREDITED`` in the database)."""
    result = reconcile(session, package, study_id, submissions(client, study_id))
    for sub in result.approvable:
        client.request("POST", f"/api/v1/submissions/{sub['id']}/transition/", {"action": "APPROVE"})
        if not client.dry_run:
            part = session.scalar(select(Participant).where(Participant.platform == "prolific",
                                                            Participant.assignment_id == sub["id"]))
            if part is not None and Status(part.status) >= Status.COMPLETED:
                part.status = int(Status.CREDITED)
            session.commit()
    return result


def read_bonus_csv(path: str | Path) -> list[tuple[str, int]]:
    """``participant_id,amount`` rows (a header line is allowed) as ``(participant, cents)``."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no bonus CSV")
    out: list[tuple[str, int]] = []
    seen: set[str] = set()
    with path.open(newline="", encoding="utf-8") as fh:
        for n, row in enumerate(csv.reader(fh), start=1):
            if not row or not "".join(row).strip():
                continue
            if n == 1 and row[0].strip().lower() in ("participant_id", "participant", "prolific_pid"):
                continue
            if len(row) != 2:
                raise ValueError(f"{path}: line {n}: expected participant_id,amount, got {row}")
            pid, amount = row[0].strip(), row[1].strip()
            try:
                value = Decimal(amount)
            except InvalidOperation:
                raise ValueError(f"{path}: line {n}: amount {amount!r} is not a number") from None
            if value <= 0 or value != value.quantize(Decimal("0.01")):
                raise ValueError(f"{path}: line {n}: amount {amount!r} must be positive with at most 2 decimals")
            if pid in seen:
                raise ValueError(f"{path}: line {n}: participant {pid} is listed twice")
            seen.add(pid)
            out.append((pid, int(value * 100)))
    return out


@dataclass
class BonusResult:
    paid: list[tuple[str, int]] = field(default_factory=list)
    already_paid: list[str] = field(default_factory=list)
    unconfirmed: list[str] = field(default_factory=list)
    unknown: list[str] = field(default_factory=list)


def pay_bonuses(client: ProlificClient, session: Session, package: Package, study_id: str,
                rows: Sequence[tuple[str, int]], *, batch: str = "1", repay_unconfirmed: bool = False) -> BonusResult:
    """Pay each ``(participant, cents)`` of ``rows`` at most once per ``(study, batch)``.

    Only participants the database holds for this Prolific study are paid (the rest are listed in
    ``unknown``). The ledger rows are committed as ``paying`` before the pay call, then ``paid``;
    a pay call that got no answer leaves them ``unconfirmed`` and raises.
    """
    result = BonusResult()
    ledger = {p.participant: p for p in session.scalars(select(PlatformPayment).where(
        PlatformPayment.platform == "prolific", PlatformPayment.platform_study == study_id,
        PlatformPayment.batch == batch))}
    todo = _bonuses_to_pay(session, package, study_id, rows, ledger, result, repay_unconfirmed)
    if not todo:
        return result
    csv_bonuses = "".join(f"{pid},{cents / 100:.2f}\n" for pid, cents in todo)
    setup = client.request("POST", "/api/v1/submissions/bonus-payments/",
                           {"study_id": study_id, "csv_bonuses": csv_bonuses}, retry=False)
    bulk = str(setup.get("id", "DRY-RUN"))
    if client.dry_run:
        client.request("POST", f"/api/v1/bulk-bonus-payments/{bulk}/pay/", None)
        result.paid = list(todo)
        return result
    for pid, cents in todo:
        row = ledger.get(pid) or PlatformPayment(platform="prolific", platform_study=study_id, participant=pid,
                                                 batch=batch)
        row.amount_cents, row.state, row.bulk_id, row.updated_at = cents, "paying", bulk, utcnow()
        session.add(row)
    session.commit()  # written before the money moves: a crash from here on never pays twice
    try:
        client.request("POST", f"/api/v1/bulk-bonus-payments/{bulk}/pay/", None, retry=False)
    except ProlificError as exc:
        refused = exc.status is not None and 400 <= exc.status < 500
        _mark(session, study_id, batch, todo, "failed" if refused else "unconfirmed")
        if refused:
            raise
        raise ProlificError(f"{exc}: the bonuses of {len(todo)} participant(s) are unconfirmed (bulk payment "
                            f"{bulk}); check the study's bonuses on Prolific, and only if they were not paid "
                            "rerun with --repay-unconfirmed", exc.status) from None
    _mark(session, study_id, batch, todo, "paid")
    result.paid = list(todo)
    return result


def _mark(session: Session, study_id: str, batch: str, todo: list[tuple[str, int]], state: str) -> None:
    """Set the ledger rows of ``todo`` to ``state`` and commit."""
    for pid, _cents in todo:
        ledger_row = session.scalar(select(PlatformPayment).where(
            PlatformPayment.platform == "prolific", PlatformPayment.platform_study == study_id,
            PlatformPayment.batch == batch, PlatformPayment.participant == pid))
        ledger_row.state, ledger_row.updated_at = state, utcnow()
    session.commit()


def _bonuses_to_pay(session: Session, package: Package, study_id: str, rows: Sequence[tuple[str, int]],
                    ledger: dict[str, PlatformPayment], result: BonusResult,
                    repay_unconfirmed: bool) -> list[tuple[str, int]]:
    """The rows still to pay; the others are sorted into ``result`` (unknown, paid, unconfirmed)."""
    todo: list[tuple[str, int]] = []
    for pid, cents in rows:
        held = session.scalar(select(Participant.id).join(Worker, Participant.worker_pk == Worker.id).where(
            Participant.platform == "prolific", Participant.hit_id == study_id,
            Participant.study == package.study_id, Worker.worker_id == pid))
        paid = ledger.get(pid)
        if held is None:
            result.unknown.append(pid)
        elif paid is not None and paid.state == "paid":
            result.already_paid.append(pid)
        elif paid is not None and paid.state in ("paying", "unconfirmed") and not repay_unconfirmed:
            result.unconfirmed.append(pid)
        else:
            todo.append((pid, cents))
    return todo


def study_status(client: ProlificClient, study_id: str) -> dict[str, Any]:
    """The study's state and its submissions counted by status."""
    study = client.request("GET", f"/api/v1/studies/{study_id}/")
    keys = ("id", "name", "internal_name", "status", "total_available_places", "places_taken",
            "number_of_submissions", "reward", "estimated_completion_time")
    counts: dict[str, int] = {}
    for sub in submissions(client, study_id):
        counts[sub.get("status", "?")] = counts.get(sub.get("status", "?"), 0) + 1
    return {**{k: study.get(k) for k in keys if k in study}, "submissions": counts}


def test_study(client: ProlificClient, study_id: str, email: str | None = None) -> dict[str, Any]:
    """Prolific's own test run of a draft study (a test participant first, if ``email``)."""
    out: dict[str, Any] = {}
    if email:
        out["test_participant"] = client.request("POST", "/api/v1/researchers/participants/", {"email": email},
                                                 retry=False).get("participant_id")
    out.update(client.request("POST", f"/api/v1/studies/{study_id}/test-study/", None, retry=False))
    return out
