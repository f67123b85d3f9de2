"""Issue 39: the trial page's banners (connection lost, window too small, a notice) stack at the
top instead of covering each other, in real headless Chromium at 1366 x 768 and at a phone's
390 x 844 (where the window-too-small refusal shows too). Screenshots: ``docs/img/participant/``
with ``B2F_DOCS_SCREENSHOTS=1``, else the test's folder."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from browser_support import serving, to_practice

pytest_plugins = ("server_fixtures",)
DOCS = Path(__file__).resolve().parents[1] / "docs" / "img" / "participant"
NOTICE = ("Some answers did not reach the server (perhaps they were given in another tab). "
          "Please answer the current video again. (Click to close.)")
#: the visible banners' boxes, top to bottom
BOXES_JS = """() => [...document.querySelectorAll('.banner')].filter(b => !b.hidden)
  .map(b => { const r = b.getBoundingClientRect(); return {id: b.id, top: r.top, bottom: r.bottom,
              left: r.left, right: r.right}; })"""


def _show_notice(page) -> None:  # noqa: ANN001
    # the page's notice(text) (static/study.js) sets the text and unhides the box; its triggers
    # need a second tab's answers, so the test sets the same state directly
    page.evaluate("t => { const b = document.getElementById('notice'); b.textContent = t; b.hidden = false; }",
                  NOTICE)


def _assert_stacked(boxes: list[dict], ids: list[str], width: int) -> None:
    assert [b["id"] for b in boxes] == ids
    assert boxes[0]["top"] == 0
    for upper, lower in zip(boxes, boxes[1:], strict=False):
        assert lower["top"] >= upper["bottom"] - 0.5, (upper, lower)  # no overlap
    assert all(b["left"] == 0 and abs(b["right"] - width) < 1 for b in boxes)  # full width, on screen


@pytest.mark.requires_browser
def test_the_notice_and_the_offline_banner_stack(package_dir, tmp_path):
    out = DOCS if os.environ.get("B2F_DOCS_SCREENSHOTS") else tmp_path
    with serving(package_dir, tmp_path) as (_app, base, browser):
        context = browser.new_context(viewport={"width": 1366, "height": 768})
        page = context.new_page()
        page.set_default_timeout(20_000)
        to_practice(page, base, "banners")
        page.wait_for_selector("#play:not([disabled])")
        context.set_offline(True)  # the browser's own offline event shows the banner
        page.wait_for_selector("#offline:not([hidden])")
        _show_notice(page)
        _assert_stacked(page.evaluate(BOXES_JS), ["offline", "notice"], 1366)
        page.screenshot(path=str(out / "banners-stacked-laptop.png"))
        page.set_viewport_size({"width": 390, "height": 844})  # a phone: the window-too-small refusal too
        page.wait_for_selector("#too-small:not([hidden])")
        boxes = page.evaluate(BOXES_JS)
        _assert_stacked(boxes, ["offline", "too-small", "notice"], 390)
        assert boxes[-1]["bottom"] < 844  # every line readable on the phone's screen
        page.screenshot(path=str(out / "banners-stacked-phone.png"))
        context.set_offline(False)
    assert (out / "banners-stacked-phone.png").stat().st_size > 10_000
