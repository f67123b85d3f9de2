"""The scale at which the participant page shows a rendered video on a 1920-px screen, measured
in real Chromium (issue 37, point 3): the size to render at (``docs/participant.md``) and the
server setting that keeps the page from upscaling at all."""

from __future__ import annotations

from pathlib import Path

import pytest
from browser_support import serving, to_practice
from study_package_factory import write_package


def _shown(package: Path, tmp_path: Path, window: tuple[int, int], **config) -> tuple[float, float]:
    """``(width, height)`` CSS pixels of the practice video in a ``window``-sized page."""
    with serving(package, tmp_path, **config) as (_app, base, browser):
        page = browser.new_page(viewport={"width": window[0], "height": window[1]})
        page.set_default_timeout(20_000)
        to_practice(page, base, f"scale-{window[0]}x{window[1]}")
        page.wait_for_selector("#play:not([disabled])")
        box = page.evaluate("() => { const r = document.querySelector('#video').getBoundingClientRect();"
                            " return [r.width, r.height]; }")
        page.close()
    return box[0], box[1]


@pytest.mark.requires_browser
def test_page_scale_on_a_1920_screen_and_a_page_that_never_upscales(tmp_path_factory, ffmpeg_exe) -> None:
    laptop = write_package(tmp_path_factory.mktemp("v344"), ffmpeg_exe, size="688x344", clips=2,
                           main_trials=2, catch_trials=1, duration_s=0.5)
    large = write_package(tmp_path_factory.mktemp("v640"), ffmpeg_exe, size="1280x640", clips=2,
                          main_trials=2, catch_trials=1, duration_s=0.5)
    # 344-px sides (the laptop size) on a full 1920 x 1080 window: upscaled to the 2x cap
    assert _shown(laptop, tmp_path_factory.mktemp("serve_a"), (1920, 1080)) == (1376, 688)
    # the same with VIDEO_MAX_SCALE = 1: shown at the rendered size, never upscaled
    assert _shown(laptop, tmp_path_factory.mktemp("serve_b"), (1920, 1080), VIDEO_MAX_SCALE=1.0) == (688, 344)
    # 640-px sides on a 1920 x 1080 screen less the browser's toolbar and the taskbar (~960 px):
    # shown at its own size (1.01x: whole hundredths that fit)
    w, h = _shown(large, tmp_path_factory.mktemp("serve_c"), (1920, 960))
    assert 1280 <= w <= 1.02 * 1280 and 640 <= h <= 1.02 * 640, (w, h)
