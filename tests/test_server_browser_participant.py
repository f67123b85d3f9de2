"""Real headless Chromium against the real server and a real SQLite database, as participants
would meet the page (issue 23): the save queue never stops (the same link in a second browser,
a connection drop while reading the questions), the device check passes a 1366 x 657 laptop window
and the page then fits, the video fills the space it has, a hanging video is tried exactly the
configured number of times with honest status text, no ``stall`` before playback starts, an iPad
in desktop mode is refused (the consent rule: tests/test_server_launch_rules.py)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from browser_support import QUEUED_JS, serving, to_practice, trial_number, watch_and_unlock
from sqlalchemy import select
from sqlalchemy.orm import Session
from study_package_factory import write_package

from study.server.export import export_rows
from study.server.models import Event, Participant, Refusal
from study.server.served_study import load_package, min_viewport

pytest_plugins = ("server_fixtures",)
SCALE = ["strongly_a", "slightly_a", "no_difference", "slightly_b", "strongly_b"]  # keys 1-5
IPAD_DESKTOP_UA = ("Mozilla/5.0 (Macintosh; Intel Mac OS X 10_15_7) AppleWebKit/605.1.15 "
                   "(KHTML, like Gecko) Version/17.4 Safari/605.1.15")


@pytest.fixture(scope="module")
def wide_package(tmp_path_factory: pytest.TempPathFactory, ffmpeg_exe: str) -> Path:
    """The issue's study: 640 x 320 videos (two 320-px sides), 3 questions, posters."""
    return write_package(tmp_path_factory.mktemp("wide"), ffmpeg_exe, size="640x320", posters=True)


def _engine(app):  # noqa: ANN001, ANN202
    return app.extensions["b2f_study_db.engine"]


def _events(app, etype: str) -> list[Event]:  # noqa: ANN001
    with Session(_engine(app)) as s:
        return list(s.scalars(select(Event).where(Event.type == etype).order_by(Event.id)))


def _answer(page, given: dict, picks: tuple[int, ...] | None = None) -> None:  # noqa: ANN001
    """Answer the current trial with the keys 1-5 and press Next; record what was given."""
    n = trial_number(page)
    questions = page.eval_on_selector_all("fieldset.question", "els => els.map(e => e.dataset.question)")
    picks = picks or tuple((n + i) % 5 for i in range(len(questions)))
    for q, p in zip(questions, picks, strict=True):
        page.keyboard.press(str(p + 1))
        given[(n, q)] = SCALE[p]
    page.click("#next")


def _practice(page) -> None:  # noqa: ANN001
    watch_and_unlock(page)
    for key in "123":
        page.keyboard.press(key)
    page.click("#next")
    page.wait_for_url("**/trials")


def _next_trial(page, after: int) -> None:  # noqa: ANN001
    page.wait_for_function("n => { const e = document.getElementById('trial-number');"
                           " return location.pathname.endsWith('/complete') || (e && e.textContent !== String(n)); }",
                           arg=after)


def _run_to_end(page, given: dict) -> None:  # noqa: ANN001
    """Watch and answer every remaining trial, then wait for the completion page (no reload)."""
    while not page.url.endswith("/complete"):
        page.wait_for_function("() => location.pathname.endsWith('/complete') || "
                               "document.querySelector('#play:not([disabled])')", timeout=20_000)
        if page.url.endswith("/complete"):
            break
        n = trial_number(page)
        watch_and_unlock(page)
        _answer(page, given)
        _next_trial(page, n)
    page.wait_for_selector("#completion-code")


def _export(app, completed: bool = True) -> dict[tuple[int, str], str]:  # noqa: ANN001
    """``{(trial, question): response}`` of the export (every row of a completed participant)."""
    with Session(_engine(app)) as s:
        rows = export_rows(s)
    assert all(r["completed"] == ("true" if completed else "false") for r in rows)
    return {(int(r["trial"]), r["question"]): r["response"] for r in rows}


@pytest.mark.requires_browser
def test_the_same_link_in_a_second_browser_saves_everything_to_the_end(package_dir, tmp_path):
    """Browser 1 answers trials 1-3; the same link opened in a second browser (fresh
    localStorage) resumes at trial 4 and reaches the completion without a reload."""
    given: dict[tuple[int, str], str] = {}
    with serving(package_dir, tmp_path) as (app, base, browser):
        first = browser.new_context(viewport={"width": 1280, "height": 800}).new_page()
        first.set_default_timeout(20_000)
        to_practice(first, base, "two-browsers")
        _practice(first)
        for _ in range(3):
            n = trial_number(first)
            watch_and_unlock(first)
            _answer(first, given)
            _next_trial(first, n)
        first.wait_for_function(f"() => !({QUEUED_JS})().length")  # all acknowledged
        link = first.url
        first.context.close()
        second = browser.new_context(viewport={"width": 1280, "height": 800}).new_page()
        second.set_default_timeout(20_000)
        second.goto(link)
        second.wait_for_function("document.getElementById('trial-number').textContent === '4'")
        _run_to_end(second, given)
        second.wait_for_function(f"() => !({QUEUED_JS})().length")  # nothing left behind
        assert len(given) == 30 and _export(app) == given


@pytest.mark.requires_browser
def test_a_connection_drop_while_reading_loses_nothing_and_completes(package_dir, tmp_path):
    """A 2-second drop while reading the questions (nothing to send at that moment), and a drop
    while answers are sent (offline banner, visible count of waiting items): both reach the
    completion without a reload, every answer in the export."""
    given: dict[tuple[int, str], str] = {}
    with serving(package_dir, tmp_path) as (app, base, browser):
        context = browser.new_context(viewport={"width": 1280, "height": 800})
        page = context.new_page()
        page.set_default_timeout(20_000)
        to_practice(page, base, "drop")
        _practice(page)
        for _ in range(10):
            n = trial_number(page)
            watch_and_unlock(page)
            if n == 2:  # reading the questions, nothing waiting: the connection drops for 2 s
                page.wait_for_function(f"() => !({QUEUED_JS})().length")
                context.set_offline(True)
                page.wait_for_timeout(2000)
                context.set_offline(False)
            if n == 5:  # offline while the answers are sent: banner and count of waiting items
                context.set_offline(True)
            _answer(page, given)
            if n == 5:
                page.wait_for_selector("#offline:not([hidden])")
                page.wait_for_selector("#save-status:not([hidden])")
                assert "waiting" in page.text_content("#save-status")
                batches = [x for x in page.evaluate(QUEUED_JS) if x["path"] == "answers"]
                assert [len(x["body"]["answers"]) for x in batches] == [3]  # one request, three answers
                page.wait_for_timeout(2000)
                context.set_offline(False)
                page.wait_for_selector("#offline", state="hidden")
            _next_trial(page, n)
            if page.url.endswith("/complete"):
                break
        page.wait_for_selector("#completion-code")
        page.wait_for_function(f"() => !({QUEUED_JS})().length")
        assert len(given) == 30 and _export(app) == given


def _layout(page) -> dict:  # noqa: ANN001
    return page.evaluate("""() => {
        const b = (s) => document.querySelector(s).getBoundingClientRect();
        return {next: b('#next').bottom, page: document.getElementById('main').getBoundingClientRect().bottom,
                scroll_h: document.scrollingElement.scrollHeight, scroll_w: document.scrollingElement.scrollWidth,
                video_w: b('#video').width, video_h: b('#video').height,
                // every answer whole and on its fieldset's one line
                answers_cut: [...document.querySelectorAll('fieldset.question label')]
                    .filter(l => l.scrollWidth > l.clientWidth || l.getBoundingClientRect().bottom >
                                 l.closest('fieldset').getBoundingClientRect().bottom).length};
    }""")


@pytest.mark.requires_browser
def test_min_viewport_is_the_layout_as_rendered_and_a_1366x657_laptop_passes(wide_package, tmp_path):
    """At the minimum viewport the page fits with at most a few pixels to spare (the formula is
    the measured layout, not a guess); a 1366 x 657 window passes the device check and fits; the
    video is scaled to the space it has (never past 2x) on a 1920 x 1080 screen."""
    pkg = load_package(wide_package)
    width, height = min_viewport(pkg)
    assert (width, height) <= (1366, 657) and height <= 657, (width, height)
    with serving(wide_package, tmp_path) as (app, base, browser):
        for name, (w, h) in {"min": (width, height), "laptop": (1366, 657), "hd": (1920, 1080)}.items():
            page = browser.new_page(viewport={"width": w, "height": h})
            page.set_default_timeout(20_000)
            to_practice(page, base, f"fit-{name}")  # reaching the practice = the device check passed
            page.wait_for_selector("#play:not([disabled])")
            got = _layout(page)
            assert got["next"] <= h and got["scroll_h"] <= h and got["scroll_w"] <= w, (name, got)
            assert got["answers_cut"] == 0, (name, got)
            if name == "min":  # the minimum is tight: the page at native size uses it all but a few px
                assert got["video_w"] == 640 and got["video_h"] == 320, got
                assert h - got["page"] < 4, (got, h)
            if name == "laptop":  # 657 - the page's chrome leaves ~346 px for the video
                assert 340 <= got["video_h"] <= 350 and abs(got["video_w"] - 2 * got["video_h"]) <= 2, got
            if name == "hd":  # room for 2.4x; capped at 2x (upscaling further only blurs)
                assert (got["video_w"], got["video_h"]) == (1280, 640), got
            watch_and_unlock(page)
            got = _layout(page)
            assert got["next"] <= h and got["scroll_h"] <= h, (name, got)
            for key in "123":  # the practice's plays are sent with its answers (Next)
                page.keyboard.press(key)
            page.click("#next")
            page.wait_for_url("**/trials")
            plays = [e.data for e in _events(app, "play")]
            assert plays[-1]["shown"] == [round(got["video_w"]), round(got["video_h"])], plays[-1]
            page.close()
        shy = browser.new_page(viewport={"width": width, "height": height - 1})  # one pixel short: refused
        shy.goto(f"{base}/?local=one-short")
        shy.wait_for_selector("#device-help:not([hidden])")


@pytest.mark.requires_browser
def test_a_hanging_video_is_tried_exactly_the_configured_times_with_honest_status(package_dir, tmp_path):
    """Every video request hangs (never answered): 3 tries of 2 s without progress, 3 ``error``
    events and ``video_failed {"attempts": 3}``, the status says the load is slow and which try it
    is; a successful "Try again" then says what to do next, not that the video failed."""
    with serving(package_dir, tmp_path, VIDEO_TRIES=3, VIDEO_STALL_S=2, VIDEO_SLOW_S=1.5) as (app, base, browser):
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        hung: list = []  # requests held unanswered while hang[0]
        hang = [True]
        page.route("**/media/videos/**", lambda route: hung.append(route) if hang[0] else route.continue_())
        to_practice(page, base, "hanging")
        page.wait_for_function("document.getElementById('trial-status').textContent.includes('try 2 of 3')",
                               timeout=15_000)
        assert "slow" in page.text_content("#trial-status")
        page.wait_for_selector("#video-failed:not([hidden])", timeout=20_000)
        page.wait_for_timeout(4000)  # nothing more is counted after the last try
        page.wait_for_function(f"() => !({QUEUED_JS})().length")
        errors = [e.data for e in _events(app, "error")]
        failed = [e.data for e in _events(app, "video_failed")]
        assert [e["attempt"] for e in errors] == [1, 2, 3] and {e["code"] for e in errors} == {"stalled"}, errors
        assert len(failed) == 1 and failed[0]["attempts"] == 3, failed
        assert "could not be loaded" in page.text_content("#trial-status")
        hang[0] = False  # the connection recovers: "Try again" loads the video
        page.click("#video-retry")
        page.wait_for_selector("#play:not([disabled])", timeout=15_000)
        status = page.text_content("#trial-status")
        assert "could not" not in status and "Play" in status, status
        assert page.is_hidden("#video-failed")


@pytest.mark.requires_browser
def test_no_stall_event_before_playback_starts(wide_package, tmp_path):
    """Normal plays and a replay from a local server: not one ``stall`` event (each play seeks to 0
    and waits for its first frame, which is not a stall)."""
    with serving(wide_package, tmp_path) as (app, base, browser):
        page = browser.new_page(viewport={"width": 1366, "height": 657})
        page.set_default_timeout(20_000)
        to_practice(page, base, "no-stall")
        watch_and_unlock(page)
        page.click("#replay")
        page.wait_for_function("document.getElementById('video').ended", timeout=20_000)
        for key in "123":
            page.keyboard.press(key)
        page.click("#next")
        page.wait_for_url("**/trials")
        given: dict = {}
        for _ in range(3):
            n = trial_number(page)
            watch_and_unlock(page)
            _answer(page, given)
            _next_trial(page, n)
        page.wait_for_function(f"() => !({QUEUED_JS})().length")
        assert len(_events(app, "play")) == 5
        assert [e.data for e in _events(app, "stall")] == []


@pytest.mark.requires_browser
def test_an_ipad_in_desktop_mode_is_refused_unless_tablets_are_allowed(package_dir, tmp_path):
    """Macintosh User-Agent + touch + a 1024 x 1292 viewport: refused at the device check (no
    participation, a ``tablet`` refusal); a Mac without touch passes; ``ALLOW_TABLETS`` lets it in."""
    with serving(package_dir, tmp_path) as (app, base, browser):
        ipad = browser.new_context(user_agent=IPAD_DESKTOP_UA, has_touch=True,
                                   viewport={"width": 1024, "height": 1292}).new_page()
        ipad.goto(f"{base}/?local=ipad")
        ipad.wait_for_selector("#device-status.error")
        assert "tablet" in ipad.text_content("#device-status")
        assert ipad.is_hidden("#device-help")
        mac = browser.new_context(user_agent=IPAD_DESKTOP_UA, viewport={"width": 1280, "height": 800}).new_page()
        mac.goto(f"{base}/?local=mac")
        mac.wait_for_url("**/consent")
        with Session(_engine(app)) as s:
            assert [r.reason for r in s.scalars(select(Refusal))] == ["tablet"]
            assert [p.worker.worker_id for p in s.scalars(select(Participant))] == ["mac"]
    with serving(package_dir, tmp_path / "allowed", ALLOW_TABLETS=True) as (_app, base, browser):
        ipad = browser.new_context(user_agent=IPAD_DESKTOP_UA, has_touch=True,
                                   viewport={"width": 1024, "height": 1292}).new_page()
        ipad.goto(f"{base}/?local=ipad")
        ipad.wait_for_url("**/consent")


@pytest.mark.requires_browser
def test_a_second_tabs_conflicting_answer_and_fast_playback_are_explained(package_dir, tmp_path):
    """Two tabs on the same trial: the second one's different answer (409 conflict) is explained
    on the page, and the page goes on with the next open trial; a playback rate set by a script or
    an extension is put back to 1x with a message."""
    with serving(package_dir, tmp_path) as (app, base, browser):
        context = browser.new_context(viewport={"width": 1280, "height": 800})
        one = context.new_page()
        one.set_default_timeout(20_000)
        to_practice(one, base, "two-tabs")
        one.wait_for_selector("#play:not([disabled])")
        one.evaluate("document.getElementById('video').playbackRate = 4")
        one.wait_for_function("document.getElementById('trial-status').textContent.includes('normal speed')")
        assert one.evaluate("document.getElementById('video').playbackRate") == 1
        _practice(one)
        two = context.new_page()
        two.set_default_timeout(20_000)
        two.goto(one.url)
        watch_and_unlock(one)
        watch_and_unlock(two)
        given: dict = {}
        _answer(one, given, (0, 0, 0))
        one.wait_for_function(f"() => !({QUEUED_JS})().length")
        _answer(two, {}, (4, 4, 4))
        two.wait_for_selector("#notice:not([hidden])")
        assert "another tab" in two.text_content("#notice")
        two.wait_for_function("document.getElementById('trial-number').textContent === '2'")
        assert _export(app, completed=False)[(1, "naturalness")] == "strongly_a"


def _with_texts(src: Path, dst: Path, consent: dict[str, str]) -> Path:
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("instance"))
    manifest = json.loads((dst / "manifest.json").read_text())
    manifest["study"]["texts"] = {"consent": consent} if consent else {}
    (dst / "manifest.json").write_text(json.dumps(manifest))
    return dst


def test_the_consent_and_debrief_say_what_is_unknown_instead_of_broken_sentences(package_dir, tmp_path):
    from study.server.texts import texts_for

    unpaid = _with_texts(package_dir, tmp_path / "unpaid", {})
    manifest = json.loads((unpaid / "manifest.json").read_text())
    del manifest["study"]["platforms"]["mturk"]["reward"]
    (unpaid / "manifest.json").write_text(json.dumps(manifest))
    pkg = load_package(unpaid)
    texts = texts_for(pkg, min_viewport(pkg))
    assert "contact the researcher." not in texts.debrief and "contact the researcher through" in texts.debrief
    assert "as shown on the platform" not in texts.consent
    assert "<strong>Pay.</strong> The amount shown on the platform, paid on completion." in texts.consent
    paid = texts_for(load_package(package_dir), (720, 600))
    assert "<strong>Pay.</strong> $1.50 on completion." in paid.consent


@pytest.mark.parametrize(("key", "value"), [("VIDEO_TRIES", 0), ("VIDEO_TRIES", 2.5), ("VIDEO_STALL_S", 0),
                                            ("VIDEO_MAX_SCALE", 0.5), ("VIDEO_SLOW_S", "10")])
def test_video_settings_the_page_cannot_use_are_refused(package_dir, tmp_path, key, value):
    from server_support import make_config

    from study.server import create_app

    with pytest.raises(ValueError, match=key):
        create_app(make_config(package_dir, f"sqlite:///{tmp_path / 's.sqlite3'}", tmp_path, **{key: value}))


def test_the_demo_study_file_fills_the_consent_with_placeholders_that_say_so(tmp_path):
    from b2f.synth.world import generate_world
    from study.manifest.model import missing_consent_parts
    from study.stimuli.study_file import load_study_config
    from toolkit.demo import steps
    from toolkit.demo.cache import StepCache
    from toolkit.demo.config import DemoConfig

    generate_world(tmp_path / "world", 2, seed=1, duration_s=2.0, progress=False)
    for name in ("ckpt.pt", "converter.pt"):
        (tmp_path / name).write_bytes(b"")
    cfg = DemoConfig(out=tmp_path)
    captured = steps.captured_windows(cfg, StepCache(tmp_path))  # the BEAT2 windows of the tournament
    texts = load_study_config(steps.write_study_toml(cfg, tmp_path / "world", tmp_path / "ckpt.pt",
                                                     tmp_path / "converter.pt", captured)).texts
    assert missing_consent_parts(texts) == []
    assert all("PLACEHOLDER" in texts.consent[k] for k in ("researcher", "contact", "approval"))
