"""Admin pages behind a secret (HTTP Basic auth, any user name, the password is ``ADMIN_SECRET``):
the funnel (people who reached each step), counts per experiment, the catch-failure rate, refused
devices, videos that failed to load, participants with server-side timing evidence against them
(study.server.timing), and the responses export."""

from __future__ import annotations

import hmac
import io

from flask import Blueprint, Response, abort, current_app, render_template, request
from sqlalchemy import func, select

from . import context
from .db import get_session
from .lifecycle import Status
from .models import Event, Participant, Refusal

bp = Blueprint("admin", __name__, url_prefix="/admin")


@bp.before_request
def _auth():  # noqa: ANN202
    secret = current_app.config.get("ADMIN_SECRET")
    if not secret:
        abort(404)
    auth = request.authorization
    sent = auth.password if auth is not None and auth.password is not None else ""
    if not hmac.compare_digest(sent.encode(), str(secret).encode()):
        return Response("admin secret required\n", 401, {"WWW-Authenticate": 'Basic realm="b2f study admin"'})
    return None


def summary() -> dict:
    """Funnel, per-experiment counts and the catch-failure rate of the served study."""
    pkg = context.package()
    session = get_session()
    rows = session.execute(select(Participant.experiment, Participant.status, Participant.catch_failed,
                                  func.count()).where(Participant.study == pkg.study_id)
                           .group_by(Participant.experiment, Participant.status, Participant.catch_failed)).all()
    per_exp = {e.name: {"allocated": 0, "started": 0, "completed": 0, "catch_failed": 0} for e in pkg.experiments}
    for exp, status, failed, n in rows:
        st = Status(status)
        counts = per_exp.setdefault(exp, {"allocated": 0, "started": 0, "completed": 0, "catch_failed": 0})
        counts["allocated"] += n
        counts["started"] += n if st >= Status.STARTED else 0
        counts["completed"] += n if st >= Status.COMPLETED else 0
        counts["catch_failed"] += n if st >= Status.COMPLETED and failed else 0
    done = sum(c["completed"] for c in per_exp.values())
    failed = sum(c["catch_failed"] for c in per_exp.values())
    return {"study": pkg.study_id, "funnel": funnel(session, pkg.study_id), "experiments": per_exp,
            "catch_failure_rate": (failed / done) if done else None, "completed": done,
            "refusals": refusals(session, pkg.study_id), "video_failures": video_failures(session, pkg.study_id),
            "timing_flags": timing_flags(session, pkg.study_id)}


def funnel(session, study: str) -> dict[str, int]:  # noqa: ANN001 - Session
    """People who *reached* each step (not where they are now), in order, with the side exits.

    ``entered``: distinct workers who opened the study (including refused devices);
    ``device_refused``: distinct workers refused for a phone or tablet (they may have come back);
    ``checked`` passed the device check, ``consented``, ``declined``, ``started`` (practice done),
    ``completed`` (every answer held), ``submitted`` / ``credited`` (platform reconciliation).
    """
    parts = session.execute(select(Participant.worker_pk, Participant.status, Participant.device,
                                   Participant.consented_at).where(Participant.study == study)).all()
    refused = set(session.scalars(select(Refusal.worker_pk).where(Refusal.study == study)).all())
    anonymous = session.scalar(select(func.count()).select_from(Refusal).where(
        Refusal.study == study, Refusal.worker_pk.is_(None))) or 0
    refused.discard(None)
    status = [Status(s) for _w, s, _d, _c in parts]
    return {
        "entered": len({w for w, *_ in parts} | refused) + anonymous,
        "device_refused": len(refused) + anonymous,
        "checked": sum(1 for _w, _s, d, _c in parts if d is not None),
        "consented": sum(1 for *_, c in parts if c is not None),
        "declined": sum(1 for s in status if s == Status.DECLINED),
        "started": sum(1 for s in status if s >= Status.STARTED),
        "completed": sum(1 for s in status if s >= Status.COMPLETED),
        "submitted": sum(1 for s in status if s >= Status.SUBMITTED),
        "credited": sum(1 for s in status if s >= Status.CREDITED),
    }


def refusals(session, study: str) -> dict[str, int]:  # noqa: ANN001 - Session
    """Refused devices by reason (each refusal once: a worker refused twice counts twice)."""
    rows = session.execute(select(Refusal.reason, func.count()).where(Refusal.study == study)
                           .group_by(Refusal.reason)).all()
    return {reason: n for reason, n in rows}


def video_failures(session, study: str, limit: int = 50) -> list[dict]:  # noqa: ANN001 - Session
    """The latest videos a participant's page gave up loading (``video_failed`` events)."""
    rows = session.execute(select(Event.participant_id, Event.trial, Event.data, Event.at)
                           .join(Participant, Participant.id == Event.participant_id)
                           .where(Participant.study == study, Event.type == "video_failed")
                           .order_by(Event.at.desc()).limit(limit)).all()
    return [{"participant": pid[:8], "trial": trial, "attempts": (data or {}).get("attempts"),
             "code": (data or {}).get("code"), "video": str((data or {}).get("video", ""))[-20:],
             "at": at.isoformat(timespec="seconds")} for pid, trial, data, at in rows]


def timing_flags(session, study: str, limit: int = 200) -> list[dict]:  # noqa: ANN001 - Session
    """Participants flagged by the server's timing rule (``timing_flag``), latest start first."""
    rows = session.execute(select(Participant.id, Participant.platform, Participant.status,
                                  Participant.trials_started_at, Participant.timing_flag)
                           .where(Participant.study == study, Participant.timing_flag.is_not(None))
                           .order_by(Participant.trials_started_at.desc()).limit(limit)).all()
    return [{"participant": pid, "platform": platform, "status": Status(status).name.lower(),
             "started": started.isoformat(timespec="seconds") if started else None, "reason": reason}
            for pid, platform, status, started, reason in rows]


@bp.get("/")
def index():  # noqa: ANN201
    return render_template("admin.html", summary=summary(), package=context.package())


@bp.get("/summary.json")
def summary_json():  # noqa: ANN201
    return summary()


@bp.get("/responses.csv")
def export_csv():  # noqa: ANN201
    from study.server.export import write_rows

    buf = io.StringIO()
    write_rows(get_session(), buf, study=context.package().study_id)
    return Response(buf.getvalue(), 200, {"Content-Type": "text/csv; charset=utf-8",
                                         "Content-Disposition": "attachment; filename=responses.csv"})
