"""A real headless Chromium completes a whole HIT from an MTurk-style URL, like a worker: first on
an iPhone (refused before any allocation: told to return the HIT, no slot taken), then on a
desktop with a new assignment: waits for every video to end, answers with the mouse and the keys
1-5, reloads mid-study and resumes, loses the connection for a trial (answers wait in localStorage
and are sent when it is back), and submits to a local stand-in for turkSubmitTo that records the
POST; re-opening the completed link shows the code and does not post again. The export then holds
exactly the answers given."""

from __future__ import annotations

import shutil
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import parse_qs, urlencode

import pytest
from browser_support import whole_bodies
from conftest import require
from server_support import make_config
from sqlalchemy.orm import Session
from werkzeug.serving import make_server

from study.server import create_app
from study.server.export import export_rows
from study.server.models import Participant, Refusal

pytest_plugins = ("server_fixtures",)
CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run"]
SCALE = ["strongly_a", "slightly_a", "no_difference", "slightly_b", "strongly_b"]  # factory order = keys 1-5


class _Recorder(BaseHTTPRequestHandler):
    posts: list[tuple[str, dict[str, list[str]]]] = []

    def do_POST(self) -> None:  # noqa: N802 - http.server API
        body = self.rfile.read(int(self.headers.get("Content-Length", 0))).decode()
        type(self).posts.append((self.path, parse_qs(body)))
        self.send_response(200)
        self.send_header("Content-Type", "text/html")
        self.end_headers()
        self.wfile.write(b"<html><body id='mturk-done'>submitted</body></html>")

    def log_message(self, *args) -> None:  # noqa: ANN002 - quiet
        pass


def _thread(server) -> threading.Thread:  # noqa: ANN001
    t = threading.Thread(target=server.serve_forever, daemon=True)
    t.start()
    return t


@pytest.mark.requires_browser
def test_chromium_completes_a_hit(package_dir, tmp_path):
    require(CHROMIUM.exists() and shutil.which("chromium") is not None, "Debian's chromium is not installed")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        require(False, "playwright for Python is not installed")
    submit = ThreadingHTTPServer(("127.0.0.1", 0), _Recorder)
    _Recorder.posts = []
    submit_host = f"http://127.0.0.1:{submit.server_port}"
    app = create_app(make_config(package_dir, f"sqlite:///{tmp_path / 'study.sqlite3'}", tmp_path,
                                 TURK_SUBMIT_HOSTS=[submit_host]))
    web = make_server("127.0.0.1", 0, whole_bodies(app), threaded=True)
    threads = [_thread(submit), _thread(web)]
    base = f"http://127.0.0.1:{web.server_port}/?"
    ids = {"hitId": "HITB", "assignmentId": "ASGB", "workerId": "WORKERB", "turkSubmitTo": submit_host}
    entry = base + urlencode(ids)
    given: dict[tuple[int, str], str] = {}
    engine = app.extensions["b2f_study_db.engine"]

    def rows(model) -> int:  # noqa: ANN001
        with Session(engine) as s:
            return len(s.query(model).all())

    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=ARGS, headless=True)
            # the same worker first on a phone, with another assignment: refused, no slot taken
            phone = browser.new_context(**pw.devices["iPhone 13"])
            ppage = phone.new_page()
            ppage.goto(base + urlencode({**ids, "assignmentId": "ASG-PHONE"}))
            message = ppage.text_content("[data-error=phone]")
            assert "return this HIT" in message and "computer" in message
            assert ppage.query_selector("#device-retry") is None  # no "Check again" that cannot succeed
            phone.close()
            assert rows(Participant) == 0 and rows(Refusal) == 1
            context = browser.new_context(viewport={"width": 1280, "height": 800})
            page = context.new_page()
            page.set_default_timeout(20_000)
            page.goto(entry)
            page.wait_for_url("**/consent")
            assert "WORKERB" not in page.url and "ASGB" not in page.url  # opaque token only
            page.click("#consent-agree")
            page.wait_for_url("**/instructions")
            page.click("#begin-practice")

            def watch(try_seek: bool = False) -> None:
                page.wait_for_selector("#play:not([disabled])")
                assert page.is_disabled("fieldset.question >> nth=0")  # locked before viewing
                t0 = time.monotonic()
                page.click("#play")
                if try_seek:  # jumping to the end is undone; the questions wait for a full viewing
                    page.evaluate("const v = document.getElementById('video'); v.currentTime = v.duration - 0.05")
                page.wait_for_selector("fieldset.question:not([disabled])", timeout=15_000)
                assert page.evaluate("document.getElementById('video').ended")
                assert time.monotonic() - t0 >= 0.9  # the factory's videos last 1.0 s

            watch()  # the practice trial, answered with the mouse
            for q in range(3):
                page.click(f"fieldset.question >> nth={q} >> label >> nth=2")
            page.click("#next")
            page.wait_for_url("**/trials")
            reloaded = False
            for expected in range(1, 11):
                page.wait_for_function(f"document.getElementById('trial-number').textContent === '{expected}'")
                if expected == 5 and not reloaded:  # reload mid-study: resumes at trial 5
                    page.reload()
                    reloaded = True
                    page.wait_for_function("document.getElementById('trial-number').textContent === '5'")
                watch(try_seek=expected == 2)
                if expected == 7:  # the connection drops: answers wait in localStorage
                    context.set_offline(True)
                questions = page.eval_on_selector_all("fieldset.question", "els => els.map(e => e.dataset.question)")
                picks = [(expected + i) % 5 for i in range(3)]
                # question 1 with the mouse, questions 2 and 3 with the keys 1-5
                page.click(f"fieldset.question >> nth=0 >> label >> nth={picks[0]}")
                page.keyboard.press(str(picks[1] + 1))
                page.keyboard.press(str(picks[2] + 1))
                for q, p in zip(questions, picks, strict=True):
                    given[(expected, q)] = SCALE[p]
                if expected % 2:
                    page.keyboard.press("Enter")
                else:
                    page.click("#next")
                if expected == 7:
                    page.wait_for_selector("#offline:not([hidden])")
                    queued = page.evaluate("Object.keys(localStorage).map(k => JSON.parse(localStorage[k]))"
                                           ".flat().filter(x => x.path === 'answers')")
                    # the trial's three answers wait as one batch request
                    assert len(queued) == 1 and len(queued[0]["body"]["answers"]) == 3
                    context.set_offline(False)  # back online: the queue is sent, the next video loads
            page.wait_for_selector("#mturk-done", timeout=20_000)  # the stand-in got the form POST
            # the worker opens the HIT's link again: the code is shown, nothing is posted again
            again = context.new_page()
            again.goto(entry)
            again.wait_for_url("**/complete")
            assert again.text_content("#completion-code").strip()
            assert "already submitted" in again.text_content("#submit-status")
            again.wait_for_timeout(1500)
            assert len(_Recorder.posts) == 1
            browser.close()
    finally:
        web.shutdown()
        submit.shutdown()
        for t in threads:
            t.join(5)
        web.server_close()
        submit.server_close()
    assert len(_Recorder.posts) == 1
    path, form = _Recorder.posts[0]
    assert path == "/mturk/externalSubmit" and form["assignmentId"] == ["ASGB"]
    with Session(app.extensions["b2f_study_db.engine"]) as s:
        rows = export_rows(s)
    app.extensions["b2f_study_db.engine"].dispose()
    assert form["completion_code"][0] and len(rows) == 30
    assert {(int(r["trial"]), r["question"]): r["response"] for r in rows} == given
    assert all(r["completed"] == "true" and int(r["plays"]) >= 1 and int(r["rt_ms"]) >= 0 for r in rows)
