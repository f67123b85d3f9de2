"""Checks shared by the event and the answer routes: field validators, the trials' status gate and
the server-side timing flag. Each refusal is a ``StudyError`` naming the field."""

from __future__ import annotations

import re
from datetime import datetime
from typing import Any

from .errors import StudyError
from .lifecycle import Status
from .models import Participant
from .served_study import Package
from .timing import flag_text, too_fast, watch_floor_s

_KEY = re.compile(r"^[A-Za-z0-9_-]{8,64}$")


def int_field(payload: dict, name: str, lo: int, hi: int) -> int:
    """``payload[name]`` as an integer in ``[lo, hi]`` (booleans are not integers here)."""
    value = payload.get(name)
    if isinstance(value, bool) or not isinstance(value, int):
        raise StudyError("invalid_field", f"{name} must be an integer.", 422)
    if not lo <= value <= hi:
        raise StudyError("out_of_range", f"{name} must be between {lo} and {hi}.", 422)
    return value


def is_number(value: Any, lo: float, hi: float) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and lo <= value <= hi


def idempotency_key(payload: dict) -> str:
    key = payload.get("key")
    if not isinstance(key, str) or not _KEY.match(key):
        raise StudyError("invalid_field", "key must be 8-64 characters of A-Z a-z 0-9 _ -.", 422)
    return key


def distinct_keys(keys: list[str]) -> None:
    if len(set(keys)) != len(keys):
        raise StudyError("invalid_field", "the items of one request need distinct keys.", 422)


def require_started(participant: Participant) -> None:
    """409 unless the participant is in the trials (not ended, not completed, started)."""
    status = Status(participant.status)
    if status == Status.ENDED:
        raise StudyError("session_ended", "This session has ended; answers are closed.", 409)
    if status >= Status.COMPLETED:
        raise StudyError("already_completed", "This study is already completed; answers are closed.", 409)
    if status != Status.STARTED:
        raise StudyError("not_started", "The trials have not started yet.", 409)


def judge_timing(package: Package, participant: Participant, what: str, trial: int, now: datetime) -> None:
    """Flag the participant (first evidence only) if this receipt came too early (``timing``)."""
    if participant.timing_flag is not None or participant.trials_started_at is None:
        return
    floor = watch_floor_s(package, participant.plan, trial)
    if too_fast(participant.trials_started_at, now, floor):
        participant.timing_flag = flag_text(what, trial, participant.trials_started_at, now, floor)

