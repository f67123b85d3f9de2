"""``POST /answers`` in its batch form (a trial's answers in one request), on SQLite and PostgreSQL:
stored in one transaction, all or nothing, each item idempotent as in the single form."""

from __future__ import annotations

import secrets
import threading

from server_support import Walker, count, started_walker
from sqlalchemy import select
from sqlalchemy.orm import Session

from study.server.models import Answer

pytest_plugins = ("server_fixtures",)


def _items(w: Walker, trial: int, response: str = "slightly_a") -> list[dict]:
    return [{"trial": trial, "question": q["id"], "response": response, "rt_ms": 800, "key": secrets.token_hex(8)}
            for q in w.state["questions"]]


def test_a_trials_answers_in_one_request(app, client):
    w = started_walker(client)
    w.view(1)
    items = _items(w, 1)
    resp = w.post("answers", {"answers": items})
    assert resp.status_code == 201, resp.get_json()
    body = resp.get_json()
    assert body["ok"] and body["duplicate"] is False
    assert [(a["trial"], a["question"], a["duplicate"], a["plays"]) for a in body["answers"]] == [
        (1, q["id"], False, 1) for q in w.state["questions"]]
    assert count(app, Answer) == len(items)
    again = w.post("answers", {"answers": items})  # the page resends after a lost reply
    assert again.status_code == 200 and again.get_json()["duplicate"] is True
    assert all(a["duplicate"] for a in again.get_json()["answers"])
    assert count(app, Answer) == len(items)
    assert w.refresh()["next_trial"] == 2


def test_a_batch_that_repeats_some_items_stores_only_the_others(app, client):
    w = started_walker(client)
    w.view(1)
    items = _items(w, 1)
    assert w.post("answers", items[0]).status_code == 201  # the single form, then the batch
    resp = w.post("answers", {"answers": items})
    assert resp.status_code == 201
    assert [a["duplicate"] for a in resp.get_json()["answers"]] == [True] + [False] * (len(items) - 1)
    assert count(app, Answer) == len(items)


def test_a_refused_item_refuses_the_whole_batch(app, client):
    w = started_walker(client)
    w.view(1)
    held = _items(w, 1)
    assert w.post("answers", held[0]).status_code == 201
    changed = [{**held[0], "response": "strongly_b", "key": secrets.token_hex(8)}, *held[1:]]
    resp = w.post("answers", {"answers": changed})  # the first item contradicts a held answer
    assert resp.status_code == 409 and resp.get_json()["error"] == "conflict"
    assert count(app, Answer) == 1  # nothing of the batch was stored
    unviewed = _items(w, 2)
    w.post("answers", {"answers": held[1:]})
    resp = w.post("answers", {"answers": unviewed})
    assert resp.status_code == 409 and resp.get_json()["error"] == "not_viewed"


def test_batch_shape_errors(app, client):
    w = started_walker(client)
    w.view(1)
    w.view(2)
    one, two = _items(w, 1), _items(w, 2)
    cases = [
        ({"answers": []}, "invalid_field"),
        ({"answers": "x"}, "invalid_field"),
        ({"answers": [*one, *one]}, "invalid_field"),  # more items than questions
        ({"answers": [one[0], two[1]]}, "invalid_field"),  # two trials
        ({"answers": [one[0], {**one[1], "question": one[0]["question"]}]}, "invalid_field"),  # same question
        ({"answers": [one[0], {**one[1], "key": one[0]["key"]}]}, "invalid_field"),  # same key
        ({"answers": [{**one[0], "response": "maybe"}]}, "out_of_range"),
        ({"answers": [{**one[0], "question": "nope"}]}, "unknown_question"),
    ]
    for body, code in cases:
        resp = w.post("answers", body)
        assert resp.status_code == 422 and resp.get_json()["error"] == code, (body, resp.get_json())
    assert count(app, Answer) == 0


def test_concurrent_copies_of_a_batch_store_each_answer_once(app, db_url):
    client = app.test_client()
    w = started_walker(client)
    w.view(1)
    items = _items(w, 1)
    barrier, codes = threading.Barrier(6), []

    def send() -> None:
        c = app.test_client()
        barrier.wait()
        resp = c.post(f"/api/s/{w.token}/answers", json={"answers": items}, headers={"X-CSRF-Token": w.csrf})
        codes.append(resp.status_code)

    threads = [threading.Thread(target=send) for _ in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert sorted(codes) == [200] * 5 + [201], codes
    with Session(app.extensions["b2f_study_db.engine"]) as s:
        keys = sorted(s.scalars(select(Answer.idempotency_key)))
    assert keys == sorted(a["key"] for a in items)
