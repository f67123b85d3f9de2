"""Signed opaque tokens (itsdangerous): the participant token in URLs and the CSRF token.

After entry, URLs carry only ``/s/<token>/...`` where the token is the participant's random id
signed with the app secret -- never a platform id. The CSRF token is a second signature of the
same id under another salt; pages embed it and every POST must send it back.
"""

from __future__ import annotations

import hmac

from flask import current_app
from itsdangerous import BadSignature, URLSafeSerializer

from .errors import StudyError


def _serializer(salt: str) -> URLSafeSerializer:
    """The app's serializer of ``salt``, made once per app and secret (making one costs more than
    signing with it)."""
    cache = current_app.extensions.setdefault("b2f_serializers", {})
    key = (current_app.config["SECRET_KEY"], salt)
    serializer = cache.get(key)
    if serializer is None:
        serializer = cache[key] = URLSafeSerializer(key[0], salt=salt)
    return serializer


def participant_token(participant_id: str) -> str:
    return _serializer("b2f-participant").dumps(participant_id)


def read_participant_token(token: str) -> str:
    """The participant id inside ``token``; raises ``StudyError`` (403) for a forged token."""
    try:
        value = _serializer("b2f-participant").loads(token)
    except BadSignature:
        raise StudyError("bad_token", "This link is not valid (the session token was altered).", 403) from None
    if not isinstance(value, str):
        raise StudyError("bad_token", "This link is not valid.", 403)
    return value


def csrf_token(participant_id: str) -> str:
    return _serializer("b2f-csrf").dumps(participant_id)


def check_csrf(participant_id: str, sent: str | None) -> None:
    """Raise ``StudyError`` (403) unless ``sent`` is this participant's CSRF token (its signature
    is verified and its id compared: cheaper than signing the id again)."""
    try:
        value = _serializer("b2f-csrf").loads(sent) if sent else None
    except BadSignature:
        value = None
    if not isinstance(value, str) or not hmac.compare_digest(value, participant_id):
        raise StudyError("csrf", "Missing or wrong CSRF token; please reload the page.", 403)
