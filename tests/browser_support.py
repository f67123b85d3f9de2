"""Helpers of the real-Chromium tests (``tests/test_server_browser*.py``): the app on a real
threaded server with a real SQLite database, and Debian's headless Chromium through Playwright."""

from __future__ import annotations

import shutil
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from conftest import require
from server_support import make_config
from werkzeug.serving import make_server

from study.server import create_app

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run"]
#: the items waiting in the page's save queue (every ``b2f-queue-*`` key of localStorage)
QUEUED_JS = ("() => Object.keys(localStorage).filter(k => k.startsWith('b2f-queue-'))"
             ".map(k => JSON.parse(localStorage[k])).flat()")


def whole_bodies(app: Any) -> Any:
    """``app`` with each response body read (and its file closed) before the server writes it.

    werkzeug's development server leaves a ``send_file`` response's file open when the browser
    drops the connection mid-response (a page or context closed while the favicon or a video
    loads): a ``ResourceWarning`` at garbage collection, which the suite turns into a failure of
    whichever test runs then. The bodies here are small (pages, scripts, test videos)."""

    def wsgi(environ: dict, start_response: Any) -> list[bytes]:
        body = app(environ, start_response)
        try:
            return [b"".join(body)]
        finally:
            close = getattr(body, "close", None)
            if close is not None:
                close()

    return wsgi


@contextmanager
def serving(package_dir: Path, tmp_path: Path, **config: Any) -> Iterator[tuple[Any, str, Any]]:
    """``(app, base_url, browser)``: the app on a real threaded server, and a headless Chromium."""
    require(CHROMIUM.exists() and shutil.which("chromium") is not None, "Debian's chromium is not installed")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        require(False, "playwright for Python is not installed")
    app = create_app(make_config(package_dir, f"sqlite:///{tmp_path / 'study.sqlite3'}", tmp_path, **config))
    web = make_server("127.0.0.1", 0, whole_bodies(app), threaded=True)
    thread = threading.Thread(target=web.serve_forever, daemon=True)
    thread.start()
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=ARGS, headless=True)
            try:
                yield app, f"http://127.0.0.1:{web.server_port}", browser
            finally:
                browser.close()
    finally:
        web.shutdown()
        thread.join(5)
        web.server_close()
        app.extensions["b2f_study_db.engine"].dispose()


def to_practice(page: Any, base: str, name: str) -> None:
    """Enter with a local link, agree and start the practice video."""
    page.goto(f"{base}/?local={name}")
    page.wait_for_url("**/consent")
    page.click("#consent-agree")
    page.wait_for_url("**/instructions")
    page.click("#begin-practice")


def watch_and_unlock(page: Any) -> None:
    """Play the current video and wait until its questions unlock."""
    page.wait_for_selector("#play:not([disabled])")
    page.click("#play")
    page.wait_for_selector("fieldset.question:not([disabled])", timeout=20_000)


def trial_number(page: Any) -> int:
    """The number of the trial on screen (waits until the page has set it)."""
    page.wait_for_function("/^[0-9]+$/.test(document.getElementById('trial-number').textContent)")
    return int(page.text_content("#trial-number"))
