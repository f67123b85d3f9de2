"""Real headless Chromium on the participant's pages, for what a launch needs: a video that cannot
load (404) ends in a clear message within 15 s and is recorded; the study's own consent text (from
the study TOML via the manifest) is shown, with a ``<script>`` in it shown as text; at the minimum
viewport the server demands the video, every question and Next fit without scrolling, and a
smaller window is flagged on resize."""

from __future__ import annotations

import json
import shutil
import time

import pytest
from browser_support import serving, to_practice
from sqlalchemy import select
from sqlalchemy.orm import Session

from study.server.models import Event
from study.server.served_study import load_package, min_viewport

pytest_plugins = ("server_fixtures",)
pytestmark = pytest.mark.requires_browser


def test_a_video_that_cannot_load_shows_a_message_and_is_recorded(package_dir, tmp_path):
    with serving(package_dir, tmp_path) as (app, base, browser):
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.route("**/media/videos/**", lambda route: route.fulfill(status=404, body="gone"))
        to_practice(page, base, "lost-video")
        t0 = time.monotonic()
        page.wait_for_selector("#video-failed:not([hidden])", timeout=15_000)
        assert time.monotonic() - t0 < 15
        text = page.text_content("#video-failed")
        assert "could not be loaded" in text and "Reload the page" in text and "close the page" in text
        assert page.is_disabled("#play") and page.is_disabled("fieldset.question >> nth=0")
        page.wait_for_function("() => !Object.keys(localStorage).some(k => JSON.parse(localStorage[k]).length)")
        with Session(app.extensions["b2f_study_db.engine"]) as s:
            failed = s.scalars(select(Event).where(Event.type == "video_failed")).all()
            tries = s.scalars(select(Event).where(Event.type == "error")).all()
        assert len(failed) == 1 and failed[0].trial == 0 and failed[0].data["attempts"] == 4
        assert len(tries) == 4  # bounded: the first load and three retries, then the message
        admin = app.test_client().get("/admin/", auth=("admin", "admin-pw")).get_data(as_text=True)
        assert 'id="video-failures"' in admin and failed[0].participant_id[:8] in admin


def test_the_studys_own_consent_text_is_shown_and_html_is_escaped(package_dir, tmp_path):
    pkg = tmp_path / "pkg"
    shutil.copytree(package_dir, pkg, ignore=shutil.ignore_patterns("instance"))
    manifest = json.loads((pkg / "manifest.json").read_text())
    manifest["study"]["texts"] = {"consent": {
        "researcher": "Dr Ada Example", "institution": "University of Somewhere",
        "contact": "ada@example.org", "approval": "ETH-2026-042",
        "risks": "None known. <script>window.__pwned = 1</script> **really**.",
    }}
    (pkg / "manifest.json").write_text(json.dumps(manifest))
    with serving(pkg, tmp_path) as (_app, base, browser):
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.goto(f"{base}/?local=reader")
        page.wait_for_url("**/consent")
        text = page.inner_text("#consent-text")
        for part in ("Dr Ada Example", "University of Somewhere", "ada@example.org", "ETH-2026-042",
                     "10 short videos", "3 questions", "$1.50"):
            assert part in text, part
        assert "<script>window.__pwned = 1</script>" in text  # shown as text ...
        assert page.evaluate("window.__pwned") is None  # ... never run
        assert page.inner_text("#consent-text strong >> text=really") == "really"  # Markdown works


def test_questions_and_next_fit_at_the_minimum_viewport(package_dir, tmp_path):
    width, height = min_viewport(load_package(package_dir))
    with serving(package_dir, tmp_path) as (_app, base, browser):
        page = browser.new_page(viewport={"width": width, "height": height})
        page.set_default_timeout(20_000)
        to_practice(page, base, "small-window")

        def fits() -> None:
            boxes = page.evaluate("""() => [...document.querySelectorAll('#video, fieldset.question, #next')]
                .map(e => e.getBoundingClientRect().bottom)""")
            assert max(boxes) <= height, (boxes, height)
            assert page.evaluate("document.scrollingElement.scrollHeight") <= height

        for where in ("practice", "trial 1"):
            page.wait_for_selector("#play:not([disabled])")
            fits()
            page.click("#play")
            page.wait_for_selector("fieldset.question:not([disabled])", timeout=15_000)
            fits()
            assert page.is_visible("fieldset.question.current .keys-cue")  # which question 1-5 answers
            for key in "123":
                page.keyboard.press(key)
            page.click("#next")
            if where == "practice":
                page.wait_for_url("**/trials")
        page.wait_for_function("document.getElementById('trial-number').textContent === '2'")
        assert page.is_hidden("#too-small")
        page.set_viewport_size({"width": width, "height": height - 40})  # the window shrinks: flagged
        page.wait_for_selector("#too-small:not([hidden])")
        assert f"{width}\u00d7{height}" in page.text_content("#too-small")
