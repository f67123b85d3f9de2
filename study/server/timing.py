"""Server-side timing evidence: could the trials have been watched, by the server's own clock?

The page reports ``wall_ms``/``covered`` itself, so a scripted client can claim full viewings it
never made. The server therefore keeps its own receipt times (``participants.trials_started_at``
when ``POST /start`` is received, ``events.at`` and ``answers.answered_at`` when each event and
answer is first received) and checks them against the videos' durations.

The rule (docs/participant_api.md, "Server-side timing evidence"): the trials page is only shown
after ``/start`` is acknowledged and shows one trial at a time, so trial ``k``'s full-viewing
``ended`` event and its answers cannot reach the server before

    trials_started_at + MIN_WALL_FRACTION * (duration_1 + ... + duration_k) - TIMING_SLACK_S

A participant with any event or answer received earlier is flagged. A queued or offline resend
only ever arrives *later* than it was made, so a participant whose requests wait in the page's
queue and then arrive in one burst is never flagged; one that claims viewings faster than the
videos play is.
"""

from __future__ import annotations

from datetime import datetime, timezone

from .served_study import Package

#: a full viewing needs this fraction of the duration (the same rule as ``responses``)
MIN_WALL_FRACTION = 0.95
#: allowance for clock granularity between the server's receipt of ``/start`` and the first play
TIMING_SLACK_S = 1.0


def watch_floor_s(package: Package, plan: list[dict], trial: int) -> float:
    """Seconds after ``/start`` before which trial ``trial`` (1-based) cannot have been watched."""
    total = sum(package.stimuli[t["stimulus"]].duration_s for t in plan[:trial])
    return MIN_WALL_FRACTION * total - TIMING_SLACK_S


def too_fast(started_at: datetime | None, received_at: datetime, floor_s: float) -> bool:
    """True when a request received at ``received_at`` came before ``started_at + floor_s``."""
    if started_at is None:  # started before the server kept the time: not judged
        return False
    return (aware(received_at) - aware(started_at)).total_seconds() < floor_s


def flag_text(what: str, trial: int, started_at: datetime, received_at: datetime, floor_s: float) -> str:
    """The admin page's one-line reason, e.g. ``answer of trial 3 received 1.2 s after start (< 10.4 s)``."""
    elapsed = (aware(received_at) - aware(started_at)).total_seconds()
    return f"{what} of trial {trial} received {elapsed:.1f} s after start (< {floor_s:.1f} s)"


def aware(t: datetime) -> datetime:
    """``t`` as an aware datetime (naive values are UTC, as SQLite returns them)."""
    return t if t.tzinfo else t.replace(tzinfo=timezone.utc)
