"""Tampering: every attempt is refused with a clear message and stores nothing (SQLite and PostgreSQL)."""

from __future__ import annotations

from server_support import MTURK_QS, Walker, count, started_walker

from study.server.models import Answer, Participant, Worker

pytest_plugins = ("server_fixtures",)  # fixtures: package_dir, db_url, app, client


def test_changed_worker_id_for_the_same_assignment(app, client):
    started_walker(client)
    resp = client.get("/", query_string={**MTURK_QS, "workerId": "SOMEONE_ELSE"})
    assert resp.status_code == 409 and b"ids cannot change mid-session" in resp.data
    prolific = {"PROLIFIC_PID": "P1", "STUDY_ID": "S1", "SESSION_ID": "X1"}
    assert app.test_client().get("/", query_string=prolific).status_code == 302
    for changed in ({"PROLIFIC_PID": "P2"}, {"STUDY_ID": "S2"}):  # same session, other ids
        resp = app.test_client().get("/", query_string={**prolific, **changed})
        assert resp.status_code == 409 and b"ids cannot change mid-session" in resp.data
    assert count(app, Participant) == 2 and count(app, Worker) == 2


def test_ids_changing_mid_session_in_the_same_browser(app, client):
    started_walker(client)  # the test client keeps the session cookie, like a browser
    resp = client.get("/", query_string={**MTURK_QS, "assignmentId": "ASG2", "workerId": "WORKER2"})
    assert resp.status_code == 409 and b"in the middle of another session" in resp.data
    assert count(app, Participant) == 1


def test_second_participation_by_the_same_worker(app, client):
    w = started_walker(client)
    w.answer_all()
    w.post("complete")
    other = app.test_client()  # another browser, another assignment, the same worker
    resp = other.get("/", query_string={**MTURK_QS, "assignmentId": "ASG-NEW", "hitId": "HIT2"})
    assert resp.status_code == 403 and b"already taken part in this study" in resp.data
    assert count(app, Participant) == 1


def test_second_participation_across_experiments_unfinished(app, client):
    started_walker(client)
    # an unfinished first participation (in whichever experiment) also blocks a new one
    resp = app.test_client().get("/", query_string={**MTURK_QS, "assignmentId": "ASG-B"})
    assert resp.status_code == 403 and count(app, Participant) == 1


def test_worker_from_a_listed_other_study(package_dir, db_url, tmp_path):
    import json
    import shutil

    from server_support import make_config

    from study.server import create_app

    first = create_app(make_config(package_dir, db_url, tmp_path))
    took_part = Walker(first.test_client())
    took_part.enter()  # WORKER1 takes part in b2f-test (a participation starts at the device check)
    assert took_part.post("device", {"width": 1280, "height": 900}).status_code == 200
    first.extensions["b2f_study_db.engine"].dispose()
    pkg2 = tmp_path / "pkg2"  # a follow-up study that lists b2f-test as excluded
    shutil.copytree(package_dir, pkg2, ignore=shutil.ignore_patterns("instance"))
    manifest = json.loads((pkg2 / "manifest.json").read_text())
    manifest["study"].update(id="b2f-followup", exclude_studies=["b2f-test"])
    (pkg2 / "manifest.json").write_text(json.dumps(manifest))
    second = create_app(make_config(pkg2, db_url, tmp_path / "i2"))
    try:
        resp = second.test_client().get("/", query_string={**MTURK_QS, "assignmentId": "ASG-F"})
        assert resp.status_code == 403 and b"related study" in resp.data
        assert count(second, Participant) == 1  # only the first study's participant
    finally:
        second.extensions["b2f_study_db.engine"].dispose()


def test_forged_and_foreign_tokens(app, client):
    w = started_walker(client)
    token = w.token
    forged = token[:-2] + ("AA" if not token.endswith("AA") else "BB")
    resp = client.post(f"/api/s/{forged}/answers", json={}, headers={"X-CSRF-Token": w.csrf})
    assert resp.status_code == 403 and resp.get_json()["error"] == "bad_token"
    # a CSRF token of another participant does not work with this session token
    other = Walker(app.test_client(), {**MTURK_QS, "workerId": "W2", "assignmentId": "A2"})
    other.enter()
    w.view(1)
    resp = w.post("answers", {"trial": 1, "question": "naturalness", "response": "slightly_a",
                              "rt_ms": 10, "key": "abcdefgh1"}, csrf=other.csrf)
    assert resp.status_code == 403 and resp.get_json()["error"] == "csrf"
    assert count(app, Answer) == 0


def test_missing_csrf_token(app, client):
    w = started_walker(client)
    w.view(1)
    resp = client.post(f"/api/s/{w.token}/answers", json={"trial": 1, "question": "naturalness",
                       "response": "slightly_a", "rt_ms": 10, "key": "abcdefgh1"})
    assert resp.status_code == 403 and "CSRF" in resp.get_json()["message"]
    assert w.post("consent", {"agree": False}, csrf="").status_code == 403
    assert count(app, Answer) == 0


def test_replayed_answers_are_idempotent(app, client):
    w = started_walker(client)
    w.view(1)
    assert w.answer(1, "naturalness", "slightly_a", key="replay-key-1").status_code == 201
    again = w.answer(1, "naturalness", "slightly_a", key="replay-key-1")
    assert again.status_code == 200 and again.get_json()["duplicate"] is True
    changed = w.answer(1, "naturalness", "strongly_b", key="replay-key-1")
    assert changed.status_code == 409 and "cannot be changed" in changed.get_json()["message"]
    other_key = w.answer(1, "naturalness", "strongly_b", key="replay-key-2")
    assert other_key.status_code == 409 and other_key.get_json()["error"] == "conflict"
    assert count(app, Answer) == 1


def test_out_of_range_and_malformed_answers(app, client):
    w = started_walker(client)
    w.view(1)
    cases = [
        ({"trial": 1, "question": "naturalness", "response": "very_a", "rt_ms": 5, "key": "k0000001"}, "out_of_range"),
        ({"trial": 0, "question": "naturalness", "response": "slightly_a", "rt_ms": 5, "key": "k0000002"}, "out_of_range"),
        ({"trial": 11, "question": "naturalness", "response": "slightly_a", "rt_ms": 5, "key": "k0000003"}, "out_of_range"),
        ({"trial": "1", "question": "naturalness", "response": "slightly_a", "rt_ms": 5, "key": "k0000004"}, "invalid_field"),
        ({"trial": 1, "question": "beauty", "response": "slightly_a", "rt_ms": 5, "key": "k0000005"}, "unknown_question"),
        ({"trial": 1, "question": "naturalness", "response": "slightly_a", "rt_ms": -1, "key": "k0000006"}, "out_of_range"),
        ({"trial": 1, "question": "naturalness", "response": "slightly_a", "rt_ms": 5, "key": "short"}, "invalid_field"),
        ({"trial": 1, "question": "naturalness", "response": "slightly_a", "rt_ms": True, "key": "k0000008"}, "invalid_field"),
    ]
    for body, code in cases:
        resp = w.post("answers", body)
        assert resp.status_code == 422 and resp.get_json()["error"] == code, (body, resp.get_json())
    assert client.post(f"/api/s/{w.token}/answers", data="not json", content_type="application/json",
                       headers={"X-CSRF-Token": w.csrf}).status_code == 400
    assert count(app, Answer) == 0


def test_answers_out_of_order_or_unviewed(app, client):
    w = started_walker(client)
    w.view(2)
    order = w.answer(2, "naturalness", "slightly_a")
    assert order.status_code == 409 and order.get_json()["error"] == "trial_order"
    unviewed = w.answer(1, "naturalness", "slightly_a")
    assert unviewed.status_code == 409 and unviewed.get_json()["error"] == "not_viewed"
    assert count(app, Answer) == 0


def test_answers_after_completion_are_closed(app, client):
    w = started_walker(client)
    w.answer_all()
    w.post("complete")
    # a retry of a held answer is still acknowledged, a new one is refused
    assert w.answer(10, "naturalness", "slightly_a").status_code == 200
    assert w.answer(10, "naturalness", "strongly_b").status_code == 409
    assert count(app, Answer) == 30
