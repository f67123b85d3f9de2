"""One request per trial: a trial's viewing events carried by its answers, the batch form of
``POST /events``, and the state the instructions and trials pages carry (SQLite and PostgreSQL)."""

from __future__ import annotations

import json
import re
import secrets
import time

from server_support import Walker, count, make_config, started_walker
from sqlalchemy import select
from sqlalchemy.orm import Session

from study.server import create_app
from study.server.models import Answer, Event

pytest_plugins = ("server_fixtures",)


def _items(w: Walker, trial: int) -> list[dict]:
    return [{"trial": trial, "question": q["id"], "response": "slightly_a", "rt_ms": 800, "key": secrets.token_hex(8)}
            for q in w.state["questions"]]


def _viewing(trial: int, plays: int = 1, covered: float = 1.0, duration_s: float = 1.0) -> list[dict]:
    out = []
    for n in range(1, plays + 1):
        out.append({"trial": trial, "type": "play", "key": secrets.token_hex(8), "data": {"n": n}})
        out.append({"trial": trial, "type": "ended", "key": secrets.token_hex(8),
                    "data": {"covered": covered, "wall_ms": int(duration_s * 1000) + 5, "n": n}})
    return out


def _events(app) -> list[tuple[int, str, bool]]:  # noqa: ANN001
    with Session(app.extensions["b2f_study_db.engine"]) as s:
        return [(e.trial, e.type, e.full_view) for e in s.scalars(select(Event).order_by(Event.id))]


def test_a_trial_is_one_request_with_its_viewing(app, client):
    w = started_walker(client)
    body = {"answers": _items(w, 1), "events": _viewing(1, plays=2)}
    resp = w.post("answers", body)
    assert resp.status_code == 201, resp.get_json()
    reply = resp.get_json()
    assert [(e["type"], e["full_view"], e["duplicate"]) for e in reply["events"]] == [
        ("play", False, False), ("ended", True, False), ("play", False, False), ("ended", True, False)]
    assert {a["plays"] for a in reply["answers"]} == {2}  # the server counted the carried plays
    assert _events(app) == [(1, "play", False), (1, "ended", True), (1, "play", False), (1, "ended", True)]
    again = w.post("answers", body)  # a lost reply: the page resends the same body
    assert again.status_code == 200 and again.get_json()["duplicate"] is True
    assert all(e["duplicate"] for e in again.get_json()["events"])
    assert count(app, Event) == 4 and count(app, Answer) == len(body["answers"])
    assert w.refresh()["next_trial"] == 2


def test_a_partial_viewing_keeps_its_events_and_refuses_the_answers(app, client):
    w = started_walker(client)
    resp = w.post("answers", {"answers": _items(w, 1), "events": _viewing(1, covered=0.5)})
    assert resp.status_code == 409 and resp.get_json()["error"] == "not_viewed"
    assert _events(app) == [(1, "play", False), (1, "ended", False)]  # what happened is kept
    assert count(app, Answer) == 0


def test_carried_events_must_be_of_the_answers_trial(app, client):
    w = started_walker(client)
    w.view(1)
    for events in (_viewing(2), [{"trial": 1, "type": "problem", "key": secrets.token_hex(8),
                                  "data": {"reason": "frozen"}}], [], "play"):
        resp = w.post("answers", {"answers": _items(w, 1), "events": events})
        assert resp.status_code == 422 and resp.get_json()["error"] == "invalid_field", (events, resp.get_json())
    assert count(app, Answer) == 0 and count(app, Event) == 2  # only w.view's two


def test_events_in_one_request(app, client):
    w = started_walker(client)
    practice = [*_viewing(0), {"trial": 0, "type": "practice", "key": secrets.token_hex(8), "data": {}}]
    resp = w.post("events", {"events": practice})
    assert resp.status_code == 200
    assert [(e["trial"], e["type"], e["duplicate"]) for e in resp.get_json()["events"]] == [
        (0, "play", False), (0, "ended", False), (0, "practice", False)]
    assert w.post("events", {"events": practice}).get_json()["duplicate"] is True
    more = [practice[0], {"trial": 1, "type": "stall", "key": secrets.token_hex(8), "data": {"t": 0.4}}]
    assert [e["duplicate"] for e in w.post("events", {"events": more}).get_json()["events"]] == [True, False]
    assert count(app, Event) == 4
    key = secrets.token_hex(8)
    for bad in ([{"trial": 1, "type": "play", "key": key}, {"trial": 1, "type": "play", "key": key}],
                [{"trial": 1, "type": "play", "key": secrets.token_hex(8)}] * 21,
                [{"trial": 1, "type": "teleport", "key": secrets.token_hex(8)}]):
        assert w.post("events", {"events": bad}).status_code == 422
    assert count(app, Event) == 4  # a refused list stores none of its items


def test_a_play_carried_with_its_ended_is_timed_from_when_the_trial_became_playable(package_dir, db_url, tmp_path):
    """With STRICT_VIEW_TIMING the server's clock must see the video's duration pass: from the
    first stored play, or, when the play comes in the same request, from ``/start`` (trial 1)."""
    strict = create_app(make_config(package_dir, db_url, tmp_path, STRICT_VIEW_TIMING=True))
    try:
        w = started_walker(strict.test_client())
        duration = w.state["trials"][0]["duration_s"]
        fast = w.post("answers", {"answers": _items(w, 1), "events": _viewing(1, duration_s=duration)})
        assert fast.status_code == 409 and fast.get_json()["error"] == "not_viewed"  # 0 s after start
        time.sleep(duration)
        ok = w.post("answers", {"answers": _items(w, 1), "events": _viewing(1, duration_s=duration)})
        assert ok.status_code == 201, ok.get_json()
        alone = [e for e in _viewing(2, duration_s=duration) if e["type"] == "ended"]  # no play at all
        assert w.post("events", {"events": alone}).get_json()["events"][0]["full_view"] is False
    finally:
        strict.extensions["b2f_study_db.engine"].dispose()


def test_the_trial_pages_carry_the_state(app, client):
    w = Walker(client)
    w.enter()
    device = client.get(f"/s/{w.token}/device")  # a page that runs no trial carries none
    assert device.status_code == 200 and 'id="b2f-state"' not in device.get_data(as_text=True)
    w.to_trials()
    html = client.get(f"/s/{w.token}/trials").get_data(as_text=True)
    embedded = json.loads(re.search(r'<script type="application/json" id="b2f-state">(.*?)</script>', html, re.S)[1])
    assert embedded == w.refresh()


def test_the_start_carries_the_practices_events(app, client):
    w = Walker(client)
    w.enter()
    assert w.post("device", {"width": 1280, "height": 800}).status_code == 200
    assert w.post("consent", {"agree": True}).status_code == 200
    assert w.post("start", {"events": _viewing(1)}).status_code == 422  # not the practice's: refused
    assert w.refresh()["status"] == "consented" and count(app, Event) == 0
    practice = [*_viewing(0), {"trial": 0, "type": "practice", "key": secrets.token_hex(8), "data": {"answers": {}}}]
    assert w.post("start", {"events": practice}).status_code == 200
    assert w.post("start", {"events": practice}).status_code == 200  # a resend stores nothing new
    assert _events(app) == [(0, "play", False), (0, "ended", False), (0, "practice", False)]
    assert w.refresh()["status"] == "started"
