"""What the participant's page needs to run: the participant's state (``GET /state``, and the
same object embedded in the instructions and trials pages, so they need no request of their own)."""

from __future__ import annotations

from typing import Any

from flask import url_for

from . import context
from .db import get_session
from .lifecycle import NEXT_PAGE, Status
from .models import Participant
from .responses import answered, next_trial
from .tokens import csrf_token


def next_page(token: str, participant: Participant) -> str:
    """The URL of the page the participant is on now."""
    return url_for("participant.page", token=token, name=NEXT_PAGE[Status(participant.status)])


def _video(stim) -> dict[str, Any]:  # noqa: ANN001 - a package stimulus
    return {"video": url_for("media.media", kind="videos", name=stim.file.split("/", 1)[1]),
            "poster": url_for("media.media", kind="posters", name=stim.poster.split("/", 1)[1])
            if stim.poster else None,
            "duration_s": stim.duration_s, "width": stim.width, "height": stim.height}


def participant_state(token: str, participant: Participant) -> dict[str, Any]:
    """The ``State`` object of docs/participant_api.md."""
    pkg = context.package()
    held = answered(get_session(), participant)
    return {
        "ok": True,
        "status": Status(participant.status).name.lower(),
        "page": next_page(token, participant),
        "csrf_token": csrf_token(participant.id),
        "questions": [{"id": q.id, "text": q.text} for q in pkg.questions],
        "scale": [{"value": s.value, "label": s.label} for s in pkg.scale],
        "practice": _video(pkg.practice),
        "trials": [{"trial": t["position"], **_video(pkg.stimuli[t["stimulus"]])} for t in participant.plan],
        "answered": {str(k): v for k, v in held.items()},
        "next_trial": next_trial(pkg, participant, held),
        "min_viewport": list(context.viewport()),
    }
