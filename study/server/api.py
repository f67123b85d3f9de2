"""The participant JSON API (docs/participant_api.md): state, device, consent, start, events,
answers, complete. Every POST needs the page's CSRF token in ``X-CSRF-Token``."""

from __future__ import annotations

from typing import Any

from flask import Blueprint, current_app, jsonify, request

from . import context
from .db import get_session
from .enrol import device_message, is_phone, is_tablet, refuse_device
from .errors import StudyError
from .lifecycle import Status, advance
from .models import Event, Participant, utcnow
from .responses import StoredAnswer, complete, parse_answer, parse_batch, record_answers
from .state import next_page, participant_state
from .tokens import check_csrf
from .viewing import StoredEvent, parse_events, record_event, record_events

bp = Blueprint("api", __name__, url_prefix="/api/s/<token>")


def _post(token: str) -> tuple[Participant, dict[str, Any]]:
    participant = context.participant_for(token)
    check_csrf(participant.id, request.headers.get("X-CSRF-Token"))
    payload = request.get_json(silent=True)
    if payload is None:
        payload = {}
        if request.get_data():
            raise StudyError("invalid_json", "The body must be JSON.", 400)
    if not isinstance(payload, dict):
        raise StudyError("invalid_json", "The body must be a JSON object.", 400)
    return participant, payload


def _move(participant: Participant, new: Status) -> None:
    try:
        participant.status = int(advance(Status(participant.status), new))
    except ValueError as exc:
        raise StudyError("wrong_step", f"Not possible now: {exc}.", 409) from None


@bp.get("/state")
def state(token: str):  # noqa: ANN201 - Flask response
    return jsonify(participant_state(token, context.participant_for(token)))


def mobile_hint() -> bool:
    """The browser's own client hint (``Sec-CH-UA-Mobile: ?1``) that it is a phone or tablet."""
    return request.headers.get("Sec-CH-UA-Mobile", "").strip() == "?1"


@bp.post("/device")
def device(token: str):  # noqa: ANN201
    participant, payload = _post(token)
    width, height = payload.get("width"), payload.get("height")
    if not all(isinstance(v, int) and not isinstance(v, bool) and 0 < v < 100_000 for v in (width, height)):
        raise StudyError("invalid_field", "width and height must be positive integers.", 422)
    if any(not isinstance(payload.get(k, False), bool) for k in ("mobile", "touch")):
        raise StudyError("invalid_field", "mobile and touch must be true or false.", 422)
    ua = request.headers.get("User-Agent", "")
    info = {"width": width, "height": height, "user_agent": ua[:300], "touch": bool(payload.get("touch"))}
    if is_phone(ua, bool(payload.get("mobile")) or mobile_hint()) and not current_app.config["ALLOW_PHONES"]:
        platform = participant.platform
        refuse_device(get_session(), context.package(), "phone", info, participant=participant)
        raise StudyError("phone", device_message(platform), 403)
    if is_tablet(ua, info["touch"]) and not current_app.config["ALLOW_TABLETS"]:
        # the API's code stays "phone" (any refused phone or tablet); the refusal says "tablet"
        platform = participant.platform
        refuse_device(get_session(), context.package(), "tablet", info, participant=participant)
        raise StudyError("phone", device_message(platform), 403)
    need_w, need_h = context.viewport()
    if width < need_w or height < need_h:
        raise StudyError("too_small", f"Your browser window is {width}\u00d7{height} pixels; the videos "
                         f"and the questions need at least {need_w}\u00d7{need_h}. Please make the window "
                         "larger (maximise it, or press F11 for full screen) or zoom out (Ctrl and \u2212, "
                         "or \u2318 and \u2212 on a Mac); the check runs again by itself.", 422)
    if Status(participant.status) == Status.ALLOCATED:
        _move(participant, Status.CHECKED)
        participant.device = info
        get_session().commit()
    return jsonify({"ok": True, "next": next_page(token, participant)})


@bp.post("/consent")
def consent(token: str):  # noqa: ANN201
    participant, payload = _post(token)
    agree = payload.get("agree")
    if not isinstance(agree, bool):
        raise StudyError("invalid_field", "agree must be true or false.", 422)
    status = Status(participant.status)
    if agree and status < Status.CONSENTED:
        _move(participant, Status.CONSENTED)
        participant.consented_at = utcnow()
    elif not agree and status != Status.DECLINED:
        _move(participant, Status.DECLINED)
    get_session().commit()
    return jsonify({"ok": True, "next": next_page(token, participant)})


@bp.post("/start")
def start(token: str):  # noqa: ANN201
    """After the practice; may carry the practice's events (``"events": [...]``, all of trial 0)."""
    participant, payload = _post(token)
    if "events" in payload:  # stored with the move, in one transaction
        parsed = parse_events(participant, payload["events"], trial=0)
        record_events(get_session(), context.package(), participant, parsed, context.view_rules(), commit=False)
    if Status(participant.status) < Status.STARTED:
        _move(participant, Status.STARTED)
        participant.trials_started_at = utcnow()  # the trials' clock (study.server.timing)
    get_session().commit()
    return jsonify({"ok": True, "next": next_page(token, participant)})


@bp.post("/events")
def events(token: str):  # noqa: ANN201
    """One event, or several (``{"events": [...]}``, one transaction)."""
    participant, payload = _post(token)
    if "events" in payload:
        parsed = parse_events(participant, payload["events"])
        result = record_events(get_session(), context.package(), participant, parsed, context.view_rules())
        return jsonify({"ok": True, "duplicate": not any(c for _e, c in result),
                        "events": [_event_ack(e, c) for e, c in result], **_ended(participant)})
    event, created = record_event(get_session(), context.package(), participant, payload, context.view_rules())
    return jsonify({"ok": True, "duplicate": not created, "full_view": event.full_view, **_ended(participant)})


def _event_ack(event: Event | StoredEvent, created: bool) -> dict[str, Any]:
    return {"duplicate": not created, "trial": event.trial, "type": event.type, "full_view": bool(event.full_view)}


def _ended(participant: Participant) -> dict[str, bool]:
    """``{"ended": True}`` once the server has ended the session early (study.server.endings)."""
    return {"ended": True} if Status(participant.status) == Status.ENDED else {}


def _ack(answer: StoredAnswer, created: bool) -> dict[str, Any]:
    return {"duplicate": not created, "trial": answer.trial, "question": answer.question, "plays": answer.plays}


@bp.post("/answers")
def answers(token: str):  # noqa: ANN201
    """One answer, or a trial's answers together (``{"answers": [...]}``, one transaction), which may
    carry the trial's viewing events (``"events": [...]``, stored in the same transaction; kept when
    the answers are refused as ``not_viewed``, which they explain)."""
    participant, payload = _post(token)
    pkg = context.package()
    batch = "answers" in payload
    items = parse_batch(pkg, participant, payload) if batch else [parse_answer(pkg, participant, payload)]
    session, viewing = get_session(), []
    if batch and "events" in payload:  # the trial's viewing, in the answers' transaction
        parsed = parse_events(participant, payload["events"], trial=items[0].trial)
        viewing = record_events(session, pkg, participant, parsed, context.view_rules(), commit=False)
    try:
        result = record_answers(session, pkg, participant, items)
    except StudyError as exc:
        if exc.code == "not_viewed" and viewing:
            session.commit()  # the partial viewing that explains the refusal is kept
        else:
            session.rollback()  # any other refusal stores nothing
        raise
    session.commit()  # the viewing, when the answers were all retries (nothing of theirs to commit)
    created = any(c for _a, c in result)
    body = ({"ok": True, "duplicate": not created, "answers": [_ack(a, c) for a, c in result]} if batch
            else {"ok": True, **_ack(*result[0])})
    if viewing:
        body["events"] = [_event_ack(e, c) for e, c in viewing]
    return jsonify({**body, **_ended(participant)}), (201 if created else 200)


@bp.post("/complete")
def finish(token: str):  # noqa: ANN201
    participant, _payload = _post(token)
    complete(get_session(), context.package(), participant)
    return jsonify({"ok": True, "next": next_page(token, participant)})
