"""Request helpers shared by the blueprints: the package, the participant of a token."""

from __future__ import annotations

from datetime import timedelta

from flask import current_app
from sqlalchemy import select

from .db import get_session
from .endings import expire_if_stale
from .enrol import device_message
from .errors import StudyError
from .models import Participant, Refusal
from .served_study import Package, min_viewport
from .texts import Texts, texts_for
from .tokens import read_participant_token
from .viewing import ViewRules


def package() -> Package:
    return current_app.extensions["b2f_package"]


def slot_hold() -> timedelta:
    """How long an unfinished participant holds their slot: the resume window
    (``[presentation] resume_hours``; study.server.assignment)."""
    return timedelta(hours=float(package().presentation.resume_hours))


def check_timeout() -> timedelta:
    return timedelta(seconds=float(current_app.config["CHECK_TIMEOUT_S"]))


def viewport() -> tuple[int, int]:
    """The minimum viewport the trial page needs (``min_viewport``), computed once per app."""
    cached = current_app.extensions.get("b2f_viewport")
    if cached is None:
        cached = current_app.extensions["b2f_viewport"] = min_viewport(package())
    return cached


def texts() -> Texts:
    """The package's participant texts, rendered once per app."""
    cached = current_app.extensions.get("b2f_texts")
    if cached is None:
        cached = current_app.extensions["b2f_texts"] = texts_for(package(), viewport())
    return cached


def view_rules() -> ViewRules:
    return ViewRules(strict_timing=bool(current_app.config["STRICT_VIEW_TIMING"]))


def participant_for(token: str) -> Participant:
    """The participant of a signed token; 403 for a forged token, 404 for an unknown one."""
    pid = read_participant_token(token)
    participant = get_session().get(Participant, pid)
    if participant is None:
        refusal = get_session().scalar(select(Refusal).where(Refusal.participant_id == pid))
        if refusal is not None:  # a refused phone or tablet: its allocation is gone, say why again
            raise StudyError("phone", device_message(refusal.platform), 403)
    if participant is None or participant.study != package().study_id:
        raise StudyError("unknown_participant", "This session does not exist (or belongs to another study).", 404)
    expire_if_stale(get_session(), package(), participant)  # past [presentation] resume_hours: ended
    return participant
