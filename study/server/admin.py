"""Admin pages behind a secret (HTTP Basic auth, any user name, the password is ``ADMIN_SECRET``):
the funnel, counts per experiment, the catch-failure rate and the responses export."""

from __future__ import annotations

import hmac
import io

from flask import Blueprint, Response, abort, current_app, render_template, request
from sqlalchemy import func, select

from . import context
from .db import get_session
from .lifecycle import Status
from .models import Participant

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
    funnel = {s.name.lower(): 0 for s in Status if s != Status.NOT_ACCEPTED}
    per_exp = {e.name: {"allocated": 0, "started": 0, "completed": 0, "catch_failed": 0} for e in pkg.experiments}
    for exp, status, failed, n in rows:
        st = Status(status)
        funnel[st.name.lower()] += n
        counts = per_exp.setdefault(exp, {"allocated": 0, "started": 0, "completed": 0, "catch_failed": 0})
        counts["allocated"] += n
        counts["started"] += n if st >= Status.STARTED else 0
        counts["completed"] += n if st >= Status.COMPLETED else 0
        counts["catch_failed"] += n if st >= Status.COMPLETED and failed else 0
    done = sum(c["completed"] for c in per_exp.values())
    failed = sum(c["catch_failed"] for c in per_exp.values())
    return {"study": pkg.study_id, "funnel": funnel, "experiments": per_exp,
            "catch_failure_rate": (failed / done) if done else None, "completed": done}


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
