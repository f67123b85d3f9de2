"""Participant pages: entry (MTurk, Prolific, local), device check, consent, instructions with a
practice trial, trials and completion. Pages are thin shells; the JSON API does the work."""

from __future__ import annotations

import secrets

from flask import (
    Blueprint,
    abort,
    current_app,
    redirect,
    render_template,
    request,
    url_for,
)
from sqlalchemy.exc import IntegrityError

from . import context
from .db import get_session
from .endings import FAILED_CHECKS, MTURK_OUTCOME_FIELD, PROBLEMS, prolific_code
from .enrol import device_message, enrol, is_phone, is_provisional, parse_entry, refuse_device
from .errors import StudyError
from .lifecycle import NEXT_PAGE, Status
from .models import Event, Participant
from .pilot import pilot_entry
from .state import participant_state
from .tokens import csrf_token, participant_token, read_participant_token

bp = Blueprint("participant", __name__)
COOKIE = "b2f_session"
PAGES = ("device", "consent", "instructions", "trials", "complete", "ended")


def _check_cookie(ids) -> None:  # noqa: ANN001 - EntryIds
    """Refuse an entry whose ids differ from the unfinished session this browser already holds."""
    raw = request.cookies.get(COOKIE)
    if not raw:
        return
    try:
        pid = read_participant_token(raw)
    except StudyError:
        return
    other = get_session().get(Participant, pid)
    if other is None or other.study != context.package().study_id:
        return
    if not Status.ALLOCATED <= Status(other.status) <= Status.STARTED:
        return
    if is_provisional(other) and (other.platform, other.worker.worker_id) == (ids.platform, ids.worker_id):
        return  # the same worker again with new ids: the unchecked allocation is replaced
    if (other.platform, other.worker.worker_id, other.assignment_id) != (ids.platform, ids.worker_id, ids.assignment_id):
        raise StudyError("ids_changed", "This browser is in the middle of another session of this "
                         "study; ids cannot change mid-session. Please finish or return it first.", 409)


def _poster_url(pkg) -> str | None:  # noqa: ANN001 - Package
    poster = pkg.practice.poster
    return url_for("media.media", kind="posters", name=poster.split("/", 1)[1]) if poster else None


@bp.get("/")
def entry():  # noqa: ANN201 - Flask response
    ids = parse_entry(request.args, current_app.config["TURK_SUBMIT_HOSTS"])
    pkg = context.package()
    if ids is None:  # MTurk preview: the ad only, nothing written
        return render_template("ad.html", package=pkg, texts=context.texts(), poster=_poster_url(pkg),
                               min_viewport=context.viewport())
    if ids.platform == "local" and not current_app.config["ALLOW_LOCAL"]:
        raise StudyError("local_disabled", "Local links are disabled on this server.", 403)
    ua = request.headers.get("User-Agent", "")
    mobile = request.headers.get("Sec-CH-UA-Mobile", "").strip() == "?1"
    if is_phone(ua, mobile) and not current_app.config["ALLOW_PHONES"]:
        # refused before any allocation: no slot taken, not a participation; may come back on a computer
        refuse_device(get_session(), pkg, "phone", {"user_agent": ua[:300], "at": "entry"}, ids=ids)
        raise StudyError("phone", device_message(ids.platform), 403)
    pilot = bool(current_app.config["PILOT"]) or pilot_entry(request.args, current_app.config["SECRET_KEY"],
                                                              pkg.study_id)
    _check_cookie(ids)
    participant, _created = enrol(get_session(), pkg, ids, timeout=context.slot_hold(),
                                  check_timeout=context.check_timeout(), pilot=pilot)
    token = participant_token(participant.id)
    # straight to the participant's page (not through the step dispatcher: one request less)
    resp = redirect(url_for("participant.page", token=token, name=NEXT_PAGE[Status(participant.status)]))
    # MTurk frames the study cross-site: over HTTPS the cookie must be SameSite=None to be sent.
    # Behind a TLS-terminating proxy request.is_secure needs PROXY_FIX (docs/deploy.md).
    resp.set_cookie(COOKIE, token, httponly=True, secure=request.is_secure,
                    samesite="None" if request.is_secure else "Lax")
    return resp


def _first_submit(participant: Participant) -> bool:
    """True the first time the MTurk completion page is served (it then posts to MTurk by itself);
    recorded as a ``submit`` event, so re-opening the page never posts a second time."""
    session = get_session()
    session.add(Event(participant_id=participant.id, trial=0, type="submit",
                      data={"to": participant.turk_submit_to}, idempotency_key=f"mturk-submit-{participant.id}"))
    try:
        session.commit()
    except IntegrityError:
        session.rollback()
        return False
    return True


@bp.get("/pilot/<key>")
def pilot_new(key: str):  # noqa: ANN201
    """A pilot link (the admin page shows it): a new local session flagged ``pilot``."""
    pilot_entry({"PILOT": key}, current_app.config["SECRET_KEY"], context.package().study_id)
    return redirect(url_for("participant.entry", local=f"pilot-{secrets.token_hex(6)}", PILOT=key))


@bp.get("/local")
def local_new():  # noqa: ANN201
    if not current_app.config["ALLOW_LOCAL"]:
        abort(404)
    return redirect(url_for("participant.entry", local=f"lab-{secrets.token_hex(6)}"))


@bp.get("/s/<token>/")
def step(token: str):  # noqa: ANN201
    participant = context.participant_for(token)
    return redirect(url_for("participant.page", token=token, name=NEXT_PAGE[Status(participant.status)]))


@bp.get("/s/<token>/<name>")
def page(token: str, name: str):  # noqa: ANN201
    if name not in PAGES:
        abort(404)
    participant = context.participant_for(token)
    expected = NEXT_PAGE[Status(participant.status)]
    if name != expected:  # no skipping ahead, no going back
        return redirect(url_for("participant.page", token=token, name=expected))
    pkg = context.package()
    if name == "ended" and participant.ended in (FAILED_CHECKS, PROBLEMS):
        if participant.platform == "prolific":
            code = prolific_code(pkg, participant)
            if code:
                return redirect(current_app.config["PROLIFIC_COMPLETION_URL"].format(code=code))
        if participant.platform == "mturk" and participant.ended == PROBLEMS:  # no penalty: submit, marked
            return render_template("complete_mturk.html", package=pkg, participant=participant,
                                   texts=context.texts(), auto_submit=_first_submit(participant),
                                   action=f"{participant.turk_submit_to}/mturk/externalSubmit", outcome="problem",
                                   outcome_field=MTURK_OUTCOME_FIELD)
    if name == "complete":
        code = participant.completion_code
        if participant.platform == "prolific":
            prolific = pkg.platforms.get("prolific", {})
            code = prolific.get("failed_check_code" if participant.catch_failed else "completion_code", code)
            return redirect(current_app.config["PROLIFIC_COMPLETION_URL"].format(code=code))
        if participant.platform == "mturk":
            return render_template("complete_mturk.html", package=pkg, participant=participant,
                                   texts=context.texts(), auto_submit=_first_submit(participant),
                                   action=f"{participant.turk_submit_to}/mturk/externalSubmit", outcome="completed",
                                   outcome_field=MTURK_OUTCOME_FIELD)
    # the pages that run trials carry the state (GET /state's object): no request of their own
    state = participant_state(token, participant) if name in ("instructions", "trials") else None
    return render_template(f"{name}.html", package=pkg, participant=participant, token=token, state=state,
                           csrf=csrf_token(participant.id), texts=context.texts(),
                           min_viewport=context.viewport(), device_message=device_message,
                           resume_hours=pkg.presentation.resume_hours,
                           api=url_for("api.state", token=token).rsplit("/", 1)[0])
