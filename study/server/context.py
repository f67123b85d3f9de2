"""Request helpers shared by the blueprints: the package, the participant of a token."""

from __future__ import annotations

from datetime import timedelta

from flask import current_app

from .db import get_session
from .errors import StudyError
from .models import Participant
from .package import Package
from .responses import ViewRules
from .tokens import read_participant_token


def package() -> Package:
    return current_app.extensions["b2f_package"]


def start_timeout() -> timedelta:
    return timedelta(seconds=float(current_app.config["START_TIMEOUT_S"]))


def view_rules() -> ViewRules:
    return ViewRules(strict_timing=bool(current_app.config["STRICT_VIEW_TIMING"]))


def participant_for(token: str) -> Participant:
    """The participant of a signed token; 403 for a forged token, 404 for an unknown one."""
    pid = read_participant_token(token)
    participant = get_session().get(Participant, pid)
    if participant is None or participant.study != package().study_id:
        raise StudyError("unknown_participant", "This session does not exist (or belongs to another study).", 404)
    return participant
