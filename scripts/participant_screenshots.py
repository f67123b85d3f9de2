"""Screenshots of every participant page (docs/participant.md), at 1400x900, at a 1366x657 laptop
window (a 1366x768 screen minus the browser's toolbar), at 1920x1080 and at the minimum viewport
the server demands, taken with Debian's headless Chromium through Playwright.

    .venv/bin/python scripts/participant_screenshots.py PACKAGE_DIR --out docs/img/participant

PACKAGE_DIR is a built study package (``b2f study build``). The server runs on a temporary SQLite
database; nothing is written into the package.
"""

from __future__ import annotations

import argparse
import logging
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path
from urllib.parse import urlencode

from werkzeug.serving import make_server

from study.server import create_app
from study.server.served_study import load_package, min_viewport

log = logging.getLogger("participant_screenshots")
CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking"]
DESKTOP = (1400, 900)
LAPTOP = (1366, 657)  # a 1366x768 laptop with the browser's toolbar
HD = (1920, 1080)


def _serve(app):  # noqa: ANN001, ANN202
    web = make_server("127.0.0.1", 0, app, threaded=True)
    threading.Thread(target=web.serve_forever, daemon=True).start()
    return web


def _watch(page) -> None:  # noqa: ANN001
    page.wait_for_selector("#play:not([disabled])")
    page.click("#play")
    page.wait_for_selector("fieldset.question:not([disabled])", timeout=60_000)
    page.keyboard.press("2")  # one answer given: the cue moves to the next question


def _answer_rest(page) -> None:  # noqa: ANN001
    n = page.eval_on_selector_all("fieldset.question", "els => els.length")
    for _ in range(n - 1):
        page.keyboard.press("2")
    page.click("#next")


def _agree_and_begin(page) -> None:  # noqa: ANN001
    """Agree on the consent page and start the practice (each click once the page's script runs)."""
    page.wait_for_url("**/consent")
    page.wait_for_load_state()
    page.click("#consent-agree")
    page.wait_for_url("**/instructions")
    page.wait_for_load_state()
    page.click("#begin-practice")


def _all_trials(page, first: Callable[[], None] | None = None) -> None:  # noqa: ANN001
    """Watch and answer every trial; ``first()`` runs once the first trial's questions unlock."""
    while "/trials" in page.url and page.is_visible("#trial-number"):
        number = page.text_content("#trial-number")
        _watch(page)
        if first is not None:
            first()
            first = None
        _answer_rest(page)
        page.wait_for_function("n => { const e = document.getElementById('trial-number');"
                               " return !e || e.textContent !== n; }", arg=number)


def take(package_dir: Path, out: Path, sizes: dict[str, tuple[int, int]]) -> list[Path]:
    """Write ``<page>-<size name>.png`` for every page and size; returns the files."""
    from playwright.sync_api import sync_playwright

    out.mkdir(parents=True, exist_ok=True)
    shots: list[Path] = []
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as pw:
        app = create_app({"PACKAGE_DIR": str(package_dir), "INSTANCE_PATH": tmp,
                          "DATABASE_URL": f"sqlite:///{tmp}/shots.sqlite3", "ADMIN_SECRET": "shots",
                          "SECRET_KEY": "screenshots", "TURK_SUBMIT_HOSTS": ["http://127.0.0.1:9"]})
        web = _serve(app)
        base = f"http://127.0.0.1:{web.server_port}"
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
        try:
            for label, (w, h) in sizes.items():
                def shot(page, name: str, label: str = label) -> None:  # noqa: ANN001
                    path = out / f"{name}-{label}.png"
                    page.screenshot(path=str(path))
                    shots.append(path)

                ctx = browser.new_context(viewport={"width": w, "height": h})
                page = ctx.new_page()
                page.set_default_timeout(30_000)
                mturk = {"hitId": "HITS", "workerId": f"W{label}", "turkSubmitTo": "http://127.0.0.1:9"}
                page.goto(f"{base}/?" + urlencode({**mturk, "assignmentId": "ASSIGNMENT_ID_NOT_AVAILABLE"}))
                shot(page, "ad")
                page.goto(f"{base}/?local=shot-{label}")
                page.wait_for_url("**/consent")
                shot(page, "consent")
                page.click("#consent-agree")
                page.wait_for_url("**/instructions")
                shot(page, "instructions")
                page.click("#begin-practice")
                page.wait_for_selector("#play:not([disabled])")
                page.wait_for_timeout(300)
                shot(page, "practice")
                _watch(page)
                shot(page, "practice-answering")
                _answer_rest(page)
                page.wait_for_url("**/trials")
                _all_trials(page, lambda page=page: shot(page, "trial"))
                page.wait_for_url("**/complete")
                shot(page, "complete")
                ctx.close()
                # a video that cannot be loaded (every video answers 404)
                ctx = browser.new_context(viewport={"width": w, "height": h})
                page = ctx.new_page()
                page.route("**/media/videos/**", lambda route: route.fulfill(status=404, body="gone"))
                page.goto(f"{base}/?local=lost-{label}")
                _agree_and_begin(page)
                page.wait_for_selector("#video-failed:not([hidden])", timeout=30_000)
                shot(page, "video-failed")
                ctx.close()
                # a phone (iPhone User-Agent): refused at entry, told to return the HIT
                ctx = browser.new_context(viewport={"width": w, "height": h},
                                          user_agent=pw.devices["iPhone 13"]["user_agent"])
                page = ctx.new_page()
                page.goto(f"{base}/?" + urlencode({**mturk, "assignmentId": f"ASG-{label}"}))
                shot(page, "refused-phone")
                ctx.close()
            # the MTurk completion page as re-opened after its one automatic post, at every size
            for label, (w, h) in sizes.items():
                ctx = browser.new_context(viewport={"width": w, "height": h})
                page = ctx.new_page()
                page.set_default_timeout(30_000)
                entry = f"{base}/?" + urlencode({"hitId": "HITS", "workerId": f"WDONE-{label}",
                                                  "assignmentId": f"ASG-DONE-{label}",
                                                  "turkSubmitTo": "http://127.0.0.1:9"})
                page.goto(entry)
                _agree_and_begin(page)
                _watch(page)
                _answer_rest(page)
                page.wait_for_url("**/trials")
                _all_trials(page)
                # the completion page posts itself to the (closed) stand-in port at once: either URL
                page.wait_for_url(lambda url: "/complete" in url or "externalSubmit" in url)
                page.wait_for_timeout(2500)  # the automatic post (to a closed stand-in port) has gone
                page.goto(entry)
                page.wait_for_url("**/complete")
                mturk_done = out / f"complete-mturk-{label}.png"
                page.screenshot(path=str(mturk_done))
                shots.append(mturk_done)
                ctx.close()
            # a window smaller than the minimum, once; the admin page at every size
            mw, mh = sizes["min"] if "min" in sizes else DESKTOP
            ctx = browser.new_context(viewport={"width": mw - 100, "height": mh - 120})
            page = ctx.new_page()
            page.goto(f"{base}/?local=small-window")
            page.wait_for_selector("#device-help:not([hidden])")
            shot_path = out / "device-too-small.png"
            page.screenshot(path=str(shot_path))
            shots.append(shot_path)
            ctx.close()
            for label, (w, h) in sizes.items():
                ctx = browser.new_context(viewport={"width": w, "height": h},
                                          http_credentials={"username": "admin", "password": "shots"})
                page = ctx.new_page()
                page.goto(f"{base}/admin/")
                admin = out / f"admin-{label}.png"
                page.screenshot(path=str(admin), full_page=True)
                shots.append(admin)
                ctx.close()
        finally:
            browser.close()
            web.shutdown()
            app.extensions["b2f_study_db.engine"].dispose()
    return shots


def main(argv: list[str] | None = None, take_fn: Callable[..., list[Path]] = take) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("package", type=Path, help="a built study package")
    parser.add_argument("--out", type=Path, default=Path("docs/img/participant"))
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    sizes = {"desktop": DESKTOP, "laptop": LAPTOP, "hd": HD, "min": min_viewport(load_package(args.package))}
    for path in take_fn(args.package, args.out, sizes):
        log.info("wrote %s", path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
