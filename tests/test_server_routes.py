"""Flask test-client tests of every participant, media and admin route, on SQLite and PostgreSQL."""

from __future__ import annotations

import csv
import io

from server_support import MTURK_QS, SUBMIT_HOST, Walker, count, passing_catches

from contracts.responses import COLUMNS
from study.server.lifecycle import Status
from study.server.models import Answer, Event, Participant, Worker

pytest_plugins = ("server_fixtures",)  # fixtures: package_dir, db_url, app, client


def test_mturk_preview_shows_the_ad_and_writes_nothing(app, client):
    resp = client.get("/", query_string={**MTURK_QS, "assignmentId": "ASSIGNMENT_ID_NOT_AVAILABLE"})
    assert resp.status_code == 200
    assert b"Accept the HIT to begin" in resp.data
    assert "Set-Cookie" not in resp.headers
    assert count(app, Participant) == 0 and count(app, Worker) == 0


def test_mturk_entry_allocates_and_resumes(app, client):
    w = Walker(client)
    resp = w.enter()
    assert resp.headers["Location"].endswith("/device") and "WORKER1" not in resp.headers["Location"]
    assert w.state["status"] == "allocated" and len(w.state["trials"]) == 10
    # the same ids again (a refresh of the MTurk frame): the same participant, nothing new
    again = client.get("/", query_string=MTURK_QS)
    assert again.headers["Location"].split("/")[2] == w.token
    assert count(app, Participant) == 1
    # the step dispatcher sends an allocated participant to the device check
    assert client.get(f"/s/{w.token}/").headers["Location"].endswith("/device")
    assert client.get(f"/s/{w.token}/trials").headers["Location"].endswith("/device")
    page = client.get(f"/s/{w.token}/device")
    assert page.status_code == 200 and b'data-page="device"' in page.data
    assert client.get(f"/s/{w.token}/nonsense").status_code == 404


def test_prolific_entry_and_placeholders(app, client):
    ok = client.get("/", query_string={"PROLIFIC_PID": "p1", "STUDY_ID": "s1", "SESSION_ID": "x1"})
    assert ok.status_code == 302
    bad = client.get("/?PROLIFIC_PID={{%PROLIFIC_PID%}}&STUDY_ID=s1&SESSION_ID=x2")
    assert bad.status_code == 400 and b"unfilled placeholder" in bad.data
    missing = client.get("/", query_string={"PROLIFIC_PID": "p2", "STUDY_ID": "s1"})
    assert missing.status_code == 400 and b"missing SESSION_ID" in missing.data
    assert count(app, Participant) == 1


def test_entry_errors(app, client):
    assert client.get("/").status_code == 400
    assert b"not an MTurk host" in client.get("/", query_string={**MTURK_QS, "turkSubmitTo": "https://evil.example"}).data
    assert client.get("/", query_string={**MTURK_QS, "workerId": "a b"}).status_code == 400
    assert client.get("/local").status_code == 302
    assert count(app, Participant) == 0


def test_local_link_shows_a_code_at_the_end(app, client):
    w = Walker(client, {"local": "lab-1"})
    w.enter()
    w.to_trials()
    w.answer_all("strongly_a")
    assert w.post("complete").status_code == 200
    page = client.get(f"/s/{w.token}/complete")
    assert page.status_code == 200
    from sqlalchemy import select
    from sqlalchemy.orm import Session

    with Session(app.extensions["b2f_study_db.engine"]) as s:
        code = s.scalar(select(Participant.completion_code))
    assert f'id="completion-code">{code}<'.encode() in page.data


def test_device_check(app, client):
    w = Walker(client)
    w.enter()
    need = w.state["min_viewport"]
    # the height covers the video, the controls, every question and Next (not only the video)
    assert need[1] >= 160 + 3 * 60 and need[0] >= 320
    small = w.post("device", {"width": need[0], "height": need[1] - 1})
    assert small.status_code == 422 and small.get_json()["error"] == "too_small"
    assert w.post("device", {"width": "wide", "height": 900}).status_code == 422
    assert w.refresh()["status"] == "allocated"
    ok = w.post("device", {"width": need[0], "height": need[1]})
    assert ok.status_code == 200 and ok.get_json()["next"].endswith("/consent")


IPHONE = "Mozilla/5.0 (iPhone; CPU iPhone OS 17_0 like Mac OS X) AppleWebKit/605.1.15 Mobile/15E148"


def test_phone_refused_at_entry_takes_no_slot_and_may_come_back(app, client):
    from study.server.models import Refusal

    query = {**MTURK_QS, "workerId": "W3", "assignmentId": "ASG3"}
    phone = client.get("/", query_string=query, headers={"User-Agent": IPHONE})
    assert phone.status_code == 403 and b'data-error="phone"' in phone.data
    assert b"return this HIT" in phone.data and b"Check again" not in phone.data
    assert "Set-Cookie" not in phone.headers
    assert count(app, Participant) == 0 and count(app, Refusal) == 1
    hint = client.get("/", query_string=query, headers={"Sec-CH-UA-Mobile": "?1"})  # the client hint alone
    assert hint.status_code == 403 and count(app, Participant) == 0
    # the same worker on a computer, the same assignment or a new one: a normal participation
    w = Walker(client, {**query, "assignmentId": "ASG4"})
    w.enter()
    w.to_trials()
    w.answer_all(passing_catches(app, w.token))
    assert w.post("complete").status_code == 200
    summary = client.get("/admin/summary.json", auth=("admin", "admin-pw")).get_json()
    assert summary["refusals"] == {"phone": 2}
    assert summary["funnel"]["entered"] == 1 and summary["funnel"]["device_refused"] == 1
    assert summary["funnel"]["completed"] == 1


def test_phone_refused_at_the_device_check_frees_the_slot(app, client):
    from study.server.models import Refusal

    query = {**MTURK_QS, "workerId": "W3", "assignmentId": "ASG3"}
    w = Walker(client, query)
    w.enter()
    assert count(app, Participant) == 1
    # a phone whose User-Agent looks like a computer, caught by the page's navigator.userAgentData
    refused = w.post("device", {"width": 1280, "height": 900, "mobile": True})
    assert refused.status_code == 403 and refused.get_json()["error"] == "phone"
    assert "return this HIT" in refused.get_json()["message"]
    assert count(app, Participant) == 0 and count(app, Refusal) == 1  # the slot is free again
    page = client.get(f"/s/{w.token}/device")  # a reload says why again, it is not a 404
    assert page.status_code == 403 and b'data-error="phone"' in page.data
    summary = client.get("/admin/summary.json", auth=("admin", "admin-pw")).get_json()
    assert sum(e["allocated"] for e in summary["experiments"].values()) == 0
    again = Walker(client, query)  # the same assignment, now on a computer
    again.enter()
    assert again.token != w.token and again.state["status"] == "allocated"
    again.to_trials()


def test_an_unchecked_allocation_is_not_a_participation(app, client):
    first = Walker(client, {**MTURK_QS, "workerId": "W5", "assignmentId": "ASG5"})
    first.enter()  # never passes the device check (a window too small), returns the HIT
    second = Walker(client, {**MTURK_QS, "workerId": "W5", "assignmentId": "ASG6"})
    second.enter()  # accepts again: not "already taken part"
    assert count(app, Participant) == 1
    second.to_trials()
    third = app.test_client().get("/", query_string={**MTURK_QS, "workerId": "W5", "assignmentId": "ASG7"})
    assert third.status_code == 403 and b"already_participated" in third.data  # now it is one


def test_funnel_counts_people_who_reached_each_step(app, client):
    done = Walker(app.test_client(), {**MTURK_QS, "workerId": "F1", "assignmentId": "FA1"})
    done.enter()
    done.to_trials()
    done.answer_all(passing_catches(app, done.token))
    done.post("complete")
    started = Walker(app.test_client(), {**MTURK_QS, "workerId": "F2", "assignmentId": "FA2"})
    started.enter()
    started.to_trials()
    declined = Walker(app.test_client(), {**MTURK_QS, "workerId": "F3", "assignmentId": "FA3"})
    declined.enter()
    declined.post("device", {"width": 1280, "height": 900})
    declined.post("consent", {"agree": False})
    Walker(app.test_client(), {**MTURK_QS, "workerId": "F4", "assignmentId": "FA4"}).enter()
    app.test_client().get("/", query_string={**MTURK_QS, "workerId": "F5", "assignmentId": "FA5"}, headers={"User-Agent": IPHONE})
    funnel = client.get("/admin/summary.json", auth=("admin", "admin-pw")).get_json()["funnel"]
    assert funnel == {"entered": 5, "device_refused": 1, "checked": 3, "consented": 2, "declined": 1,
                      "started": 2, "completed": 1, "submitted": 0, "credited": 0}


def test_consent_decline_ends_politely_and_prolific_asks_to_return(app, client):
    w = Walker(client, {"PROLIFIC_PID": "p9", "STUDY_ID": "s1", "SESSION_ID": "x9"})
    w.enter()
    w.post("device", {"width": 1280, "height": 800})
    assert b"I do not agree" in client.get(f"/s/{w.token}/consent").data
    resp = w.post("consent", {"agree": False})
    assert resp.status_code == 200 and resp.get_json()["next"].endswith("/ended")
    page = client.get(f"/s/{w.token}/ended")
    assert b"return the study" in page.data
    assert w.refresh()["status"] == "declined"
    assert w.post("consent", {"agree": True}).status_code == 409  # no way back in
    assert w.post("consent", {"agree": "yes"}).status_code == 422


def test_instructions_practice_then_trials(app, client):
    w = Walker(client)
    w.enter()
    w.post("device", {"width": 1280, "height": 800})
    w.post("consent", {"agree": True})
    page = client.get(f"/s/{w.token}/instructions")
    assert page.status_code == 200 and b"<legend>" in page.data and b"practice" in page.data
    # practice viewing events (trial 0) are accepted before the trials start
    assert w.post("events", {"trial": 0, "type": "practice", "key": "practice-0001", "data": {"answers": {}}}).status_code == 200
    # an answer before the start is refused
    assert w.answer(1, "naturalness", "slightly_a").get_json()["error"] == "not_started"
    assert w.post("start").get_json()["next"].endswith("/trials")
    assert client.get(f"/s/{w.token}/trials").status_code == 200


def test_answers_complete_and_mturk_submit_form(app, client):
    w = Walker(client)
    w.enter()
    w.to_trials()
    w.answer_all(upto=9)
    early = w.post("complete")
    assert early.status_code == 409 and early.get_json()["error"] == "incomplete"
    w.refresh()
    assert w.state["next_trial"] == 10
    w.answer_all()  # only trial 10 is left
    assert w.post("complete").status_code == 200
    page = client.get(f"/s/{w.token}/complete")
    assert page.status_code == 200
    assert f'action="{SUBMIT_HOST}/mturk/externalSubmit"'.encode() in page.data
    assert b'name="assignmentId" value="ASG1"' in page.data
    assert count(app, Answer) == 30
    assert w.refresh()["status"] == "completed"
    assert w.post("complete").status_code == 200  # idempotent


def test_prolific_completion_codes(app, client):
    # the factory's instructed catch expects strongly_<method side>; the step catch fails on the
    # step side rated more natural. Answering "no_difference" everywhere fails the instructed one.
    w = Walker(client, {"PROLIFIC_PID": "p1", "STUDY_ID": "s1", "SESSION_ID": "x1"})
    w.enter()
    w.to_trials()
    w.answer_all("no_difference")
    w.post("complete")
    plan = _plan(app)
    has_instructed = any(t["kind"] == "instructed" for t in plan)
    loc = client.get(f"/s/{w.token}/complete").headers["Location"]
    assert loc == "https://app.prolific.com/submissions/complete?cc=" + ("FA1LED" if has_instructed else "C0MPLETE")


def _plan(app):  # noqa: ANN001, ANN202
    from sqlalchemy import select
    from sqlalchemy.orm import Session

    with Session(app.extensions["b2f_study_db.engine"]) as s:
        return s.scalar(select(Participant.plan))


def test_events_validation(app, client):
    w = Walker(client)
    w.enter()
    w.to_trials()
    assert w.post("events", {"trial": 1, "type": "teleport", "key": "k" * 10}).status_code == 422
    assert w.post("events", {"trial": 99, "type": "play", "key": "k" * 10}).status_code == 422
    assert w.post("events", {"trial": 1, "type": "ended", "key": "k" * 11, "data": {}}).status_code == 422
    part = w.post("events", {"trial": 1, "type": "ended", "key": "k" * 12, "data": {"covered": 0.5, "wall_ms": 2000}})
    assert part.get_json()["full_view"] is False
    dup = w.post("events", {"trial": 1, "type": "ended", "key": "k" * 12, "data": {"covered": 0.5, "wall_ms": 2000}})
    assert dup.get_json()["duplicate"] is True
    assert count(app, Event) == 1
    assert w.post("events", {"trial": 1, "type": "stall", "key": "s" * 10, "data": {"t": 0.4}}).status_code == 200


def test_strict_view_timing(package_dir, db_url, tmp_path):
    from server_support import make_config

    from study.server import create_app

    strict = create_app(make_config(package_dir, db_url, tmp_path, STRICT_VIEW_TIMING=True))
    try:
        w = Walker(strict.test_client())
        w.enter()
        w.to_trials()
        w.post("events", {"trial": 1, "type": "play", "key": "p" * 10})
        # the client claims a full viewing at once, but the server's clock saw ~0 s of a 1 s video
        resp = w.post("events", {"trial": 1, "type": "ended", "key": "e" * 10, "data": {"covered": 1.0, "wall_ms": 1005}})
        assert resp.get_json()["full_view"] is False
        assert w.answer(1, "naturalness", "slightly_a").get_json()["error"] == "not_viewed"
    finally:
        strict.extensions["b2f_study_db.engine"].dispose()


def test_media_range_and_caching(app, client):
    w = Walker(client)
    w.enter()
    url = w.state["trials"][0]["video"]

    def get(path, **kw):  # noqa: ANN001, ANN202 - close the streamed file at once
        resp = client.get(path, **kw)
        data = resp.data
        resp.close()
        return resp, data

    full, body = get(url)
    assert full.status_code == 200 and full.headers["Accept-Ranges"] == "bytes"
    assert "immutable" in full.headers["Cache-Control"] and full.headers["Content-Type"] == "video/mp4"
    part, chunk = get(url, headers={"Range": "bytes=0-99"})
    assert part.status_code == 206 and len(chunk) == 100 and chunk == body[:100]
    assert part.headers["Content-Range"] == f"bytes 0-99/{len(body)}"
    assert get(url, headers={"If-None-Match": full.headers["ETag"]})[0].status_code == 304
    assert get("/media/videos/" + "0" * 64 + ".mp4")[0].status_code == 404
    assert get("/media/videos/..%2Fmanifest.json")[0].status_code == 404
    assert get("/media/../manifest.json")[0].status_code == 404


def test_admin_pages(app, client):
    assert client.get("/admin/").status_code == 401
    assert client.get("/admin/", auth=("x", "wrong")).status_code == 401
    w = Walker(client)
    w.enter()
    w.to_trials()
    w.answer_all()
    w.post("complete")
    page = client.get("/admin/", auth=("admin", "admin-pw"))
    assert page.status_code == 200 and b"Catch-failure rate" in page.data
    summary = client.get("/admin/summary.json", auth=("admin", "admin-pw")).get_json()
    assert summary["completed"] == 1 and summary["funnel"]["completed"] == 1
    assert sum(e["allocated"] for e in summary["experiments"].values()) == 1
    exp = client.get("/admin/responses.csv", auth=("admin", "admin-pw"))
    rows = list(csv.DictReader(io.StringIO(exp.get_data(as_text=True))))
    assert tuple(rows[0]) == COLUMNS and len(rows) == 30
    assert all(r["worker_hash"] != "WORKER1" and "WORKER1" not in r.values() for r in rows)


def test_admin_disabled_without_secret(package_dir, db_url, tmp_path):
    from server_support import make_config

    from study.server import create_app

    a = create_app(make_config(package_dir, db_url, tmp_path, ADMIN_SECRET=None))
    try:
        assert a.test_client().get("/admin/").status_code == 404
    finally:
        a.extensions["b2f_study_db.engine"].dispose()


def test_unknown_and_forged_tokens(app, client):
    from study.server.tokens import participant_token

    with app.app_context():
        unknown = participant_token("0" * 32)
    assert client.get(f"/api/s/{unknown}/state").status_code == 404
    forged = client.get("/api/s/IjAwMDAi.forgedsignature/state")
    assert forged.status_code == 403 and forged.get_json()["error"] == "bad_token"
    assert client.get("/s/IjAwMDAi.forgedsignature/").status_code == 403


def test_lifecycle_status_values_in_db(app, client):
    w = Walker(client)
    w.enter()
    w.to_trials()
    from sqlalchemy import select
    from sqlalchemy.orm import Session

    with Session(app.extensions["b2f_study_db.engine"]) as s:
        assert s.scalar(select(Participant.status)) == Status.STARTED


def test_replays_are_counted_by_the_server(app, client):
    w = Walker(client)
    w.enter()
    w.to_trials()
    w.view(1)  # one play + a full viewing
    w.post("events", {"trial": 1, "type": "play", "key": "replay-0001", "data": {"n": 2}})  # a replay
    resp = w.answer(1, "naturalness", "slightly_a")
    assert resp.status_code == 201 and resp.get_json()["plays"] == 2


def test_mturk_preview_shows_pay_duration_and_an_example(app, client):
    page = client.get("/", query_string={**MTURK_QS, "assignmentId": "ASSIGNMENT_ID_NOT_AVAILABLE"})
    html = page.get_data(as_text=True)
    assert "$1.50" in html and "about " in html and "minutes" in html  # the factory's reward
    assert "10 short videos" in html and "3 questions" in html
    assert 'rel="icon"' in html and client.get("/favicon.ico").status_code == 301


def test_mturk_completion_page_posts_only_once(app, client):
    w = Walker(client)
    w.enter()
    w.to_trials()
    w.answer_all(passing_catches(app, w.token))
    w.post("complete")
    first = client.get(f"/s/{w.token}/complete").get_data(as_text=True)
    assert 'data-auto="1"' in first and 'id="completion-code"' in first
    again = client.get("/", query_string=MTURK_QS, follow_redirects=True).get_data(as_text=True)
    assert 'data-auto' not in again and "already submitted" in again and 'id="completion-code"' in again


def test_cookie_is_secure_behind_a_trusted_proxy_only(package_dir, db_url, tmp_path):
    from server_support import make_config

    from study.server import create_app

    https = {"X-Forwarded-Proto": "https", "X-Forwarded-For": "203.0.113.9"}
    for hops, secure in ((0, False), (1, True)):
        a = create_app(make_config(package_dir, db_url, tmp_path / str(hops), PROXY_FIX=hops))
        try:
            resp = a.test_client().get("/", query_string={**MTURK_QS, "assignmentId": f"P{hops}"}, headers=https)
            cookie = resp.headers["Set-Cookie"]
            assert ("Secure" in cookie and "SameSite=None" in cookie) is secure, cookie
            assert ("SameSite=Lax" in cookie) is not secure
        finally:
            a.extensions["b2f_study_db.engine"].dispose()
