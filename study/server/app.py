"""The Flask app factory of the HIT server.

Configuration, lowest to highest precedence: the defaults below, ``instance/config.py``, environment
variables ``B2F_STUDY_PACKAGE``, ``B2F_STUDY_DB``, ``B2F_STUDY_SECRET``, ``B2F_ADMIN_SECRET``,
``B2F_STRICT_VIEW_TIMING``, ``B2F_PROXY_FIX``, and ``test_config``. Without a configured secret one is created once in
the instance folder (so several gunicorn workers share it).
"""

from __future__ import annotations

import logging
import os
import secrets
from pathlib import Path
from typing import Any

from flask import Flask, Request, Response, jsonify, redirect, render_template, request, url_for
from flask.json.provider import DefaultJSONProvider
from flask.sessions import NullSession, SessionInterface
from werkzeug.exceptions import HTTPException
from werkzeug.middleware.proxy_fix import ProxyFix

from study.manifest.model import consent_refusal

from . import admin, api, db, media, openapi, participant
from .errors import StudyError
from .served_study import load_package

log = logging.getLogger(__name__)

DEFAULTS: dict[str, Any] = {
    "PACKAGE_DIR": None,
    "DATABASE_URL": None,  # default: sqlite in the instance folder
    "SECRET_KEY": None,
    "ADMIN_SECRET": None,  # admin pages are disabled without one
    # an unfinished participant holds their slot for the package's [presentation] resume_hours
    # (study.server.assignment); one that has not passed the device check only this long
    "CHECK_TIMEOUT_S": 900,
    # trusted reverse proxies in front of the app (0 = none): with N > 0 the last N hops'
    # X-Forwarded-Proto/-For/-Host are believed (werkzeug's ProxyFix), so HTTPS ending at nginx
    # is seen as HTTPS and the session cookie is Secure; SameSite=None (MTurk's iframe)
    "PROXY_FIX": 0,
    "STRICT_VIEW_TIMING": False,  # True: also time play->ended on the server clock
    "ALLOW_PHONES": False,
    "ALLOW_TABLETS": False,  # True: an iPad in desktop mode (Macintosh UA + touch) may take part
    # the trial page's video loading (static/study.js): tries of one video (the first load and
    # the retries), seconds without loading progress that fail a try, seconds after which the
    # page says the load is slow; and the largest upscaling of a video to fill the window
    "VIDEO_TRIES": 4,
    "VIDEO_STALL_S": 12.0,
    "VIDEO_SLOW_S": 10.0,
    "VIDEO_MAX_SCALE": 2.0,
    "ALLOW_LOCAL": True,
    "TURK_SUBMIT_HOSTS": ["https://www.mturk.com", "https://workersandbox.mturk.com"],
    "PROLIFIC_COMPLETION_URL": "https://app.prolific.com/submissions/complete?cc={code}",
    "VIDEO_MAX_AGE_S": 7 * 24 * 3600,
    "CREATE_TABLES": True,
    "PILOT": False,  # True (b2f study serve --pilot, or a pilot package): every new participant is a pilot (study.server.pilot)
    "PROBLEM_AFTER_S": 3.0,  # seconds of playback before the trial page offers "Report a problem"
}
ENV = {
    "B2F_STUDY_PACKAGE": "PACKAGE_DIR",
    "B2F_STUDY_DB": "DATABASE_URL",
    "B2F_STUDY_SECRET": "SECRET_KEY",
    "B2F_ADMIN_SECRET": "ADMIN_SECRET",
}


#: error codes of werkzeug's HTTP errors under /api/ (docs/openapi.yaml, Error)
HTTP_ERROR_CODES = {400: "bad_request", 404: "not_found", 405: "method_not_allowed", 413: "too_large",
                    500: "server_error"}


class NoSessionInterface(SessionInterface):
    """No Flask cookie session: the server keeps its state in the database and its own signed
    tokens, so it never reads or writes ``flask.session`` — and does not pay for a signing
    serializer on every request (Flask's default builds one per request)."""

    def open_session(self, app: Flask, request: Request) -> NullSession:  # noqa: ARG002
        return self.make_null_session(app)

    def save_session(self, app: Flask, session: NullSession, response: Response) -> None:  # noqa: ARG002
        return None


def _no_constant(name: str) -> float:
    raise ValueError(f"{name} is not valid JSON")


class StrictJSONProvider(DefaultJSONProvider):
    """Flask's JSON, refusing ``NaN``/``Infinity`` in request bodies (PostgreSQL's JSON cannot
    store them; such a body is answered 400 ``invalid_json``)."""

    def loads(self, s: str | bytes, **kwargs: Any) -> Any:
        kwargs.setdefault("parse_constant", _no_constant)
        return super().loads(s, **kwargs)


def _instance_secret(instance: Path) -> str:
    path = instance / "secret_key"
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        return path.read_text().strip()
    with os.fdopen(fd, "w") as fh:
        fh.write(secrets.token_hex(32))
    return path.read_text().strip()


#: settings that are gone, and where their rule lives now
REMOVED_SETTINGS = {
    "START_TIMEOUT_S": "an unfinished participant's slot is held for the study's [presentation] "
                       "resume_hours (the study TOML), the window in which they can resume",
}


def _check_removed_settings(config: dict[str, Any]) -> None:
    for key, instead in REMOVED_SETTINGS.items():
        if key in config:
            raise ValueError(f"{key} is no longer a setting: {instead}")


def _check_video_settings(config: dict[str, Any]) -> None:
    """Refuse video settings the page cannot use (the message names the setting)."""
    tries = config["VIDEO_TRIES"]
    if isinstance(tries, bool) or not isinstance(tries, int) or not 1 <= tries <= 20:
        raise ValueError(f"VIDEO_TRIES must be an integer from 1 to 20, got {tries!r}")
    for key, lo in (("VIDEO_STALL_S", 0.5), ("VIDEO_SLOW_S", 0.5), ("VIDEO_MAX_SCALE", 1.0)):
        value = config[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not lo <= value <= 1000:
            raise ValueError(f"{key} must be a number from {lo} to 1000, got {value!r}")


def _configure(app: Flask, cfg: dict[str, Any], package_dir: str) -> None:
    """The app's settings, lowest to highest precedence (the module docstring), and the defaults
    that need the instance folder (the secret, the SQLite file)."""
    app.config.from_mapping(DEFAULTS)
    app.config.from_pyfile("config.py", silent=True)
    for env, key in ENV.items():
        if os.environ.get(env):
            app.config[key] = os.environ[env]
    if os.environ.get("B2F_PROXY_FIX"):
        app.config["PROXY_FIX"] = int(os.environ["B2F_PROXY_FIX"])
    if os.environ.get("B2F_STRICT_VIEW_TIMING"):
        app.config["STRICT_VIEW_TIMING"] = os.environ["B2F_STRICT_VIEW_TIMING"] not in ("0", "false", "no")
    app.config.update(cfg)
    app.config["PACKAGE_DIR"] = package_dir
    Path(app.instance_path).mkdir(parents=True, exist_ok=True)
    if not app.config["SECRET_KEY"]:
        app.config["SECRET_KEY"] = _instance_secret(Path(app.instance_path))
    if not app.config["DATABASE_URL"]:
        app.config["DATABASE_URL"] = f"sqlite:///{Path(app.instance_path) / 'study.sqlite3'}"
    _check_removed_settings(app.config)
    _check_video_settings(app.config)


def _trust_proxies(app: Flask) -> None:
    hops = int(app.config["PROXY_FIX"] or 0)
    if hops < 0:
        raise ValueError(f"PROXY_FIX must be the number of trusted proxies (>= 0), got {hops}")
    if hops:
        app.wsgi_app = ProxyFix(app.wsgi_app, x_for=hops, x_proto=hops, x_host=hops, x_port=hops)


def _install_handlers(app: Flask) -> None:
    """The favicon, the error pages (JSON under /api/) and the headers of every response."""

    @app.get("/favicon.ico")
    def _favicon():  # noqa: ANN202 - Flask response
        return redirect(url_for("static", filename="favicon.svg"), 301)

    @app.errorhandler(StudyError)
    def _study_error(exc: StudyError):  # noqa: ANN202 - Flask response
        if request.path.startswith("/api/"):
            return jsonify(exc.to_json()), exc.status
        return render_template("error.html", error=exc, package=app.extensions["b2f_package"]), exc.status

    @app.errorhandler(HTTPException)
    def _http_error(exc: HTTPException):  # noqa: ANN202 - Flask response
        if not request.path.startswith("/api/"):
            return exc
        code = HTTP_ERROR_CODES.get(exc.code or 500, "http_error")
        return jsonify({"ok": False, "error": code, "message": exc.description or exc.name}), exc.code

    @app.after_request
    def _headers(resp):  # noqa: ANN001, ANN202 - Flask response
        resp.headers.setdefault("X-Content-Type-Options", "nosniff")
        resp.headers.setdefault("Referrer-Policy", "no-referrer")
        if not request.path.startswith("/media/"):
            resp.headers.setdefault("Cache-Control", "no-store")
        return resp


def _check_consent(app: Flask, package_dir: str) -> None:
    """The one consent rule (``study.manifest.model.consent_refusal``): a package whose consent does
    not let participants reach the researcher is refused, unless it was built as a pilot — then it
    is served with a warning and every participant is a pilot."""
    pkg = app.extensions["b2f_package"]
    problem = consent_refusal(pkg.texts)
    where = Path(package_dir) / "manifest.json"
    if problem and not pkg.pilot:
        raise ValueError(f"{where}: {problem}")
    if pkg.pilot:
        app.config["PILOT"] = True
        if problem:
            log.warning("%s: a pilot package: %s", where, problem)


def create_app(test_config: dict[str, Any] | None = None) -> Flask:
    """Build the app for one study package.

    Parameters
    ----------
    test_config : settings that override everything else (tests, ``b2f study serve``).

    Raises
    ------
    ValueError : a setting is invalid, or the consent lacks the researcher, a contact or the
        approval and the package is not a pilot (the message names the manifest).
    """
    cfg = dict(test_config or {})
    package_dir = cfg.get("PACKAGE_DIR") or os.environ.get("B2F_STUDY_PACKAGE")
    if not package_dir:
        raise ValueError("no study package: set PACKAGE_DIR or B2F_STUDY_PACKAGE")
    instance = Path(cfg.get("INSTANCE_PATH") or os.environ.get("B2F_STUDY_INSTANCE")
                    or Path(package_dir).resolve() / "instance")
    app = Flask(__name__, instance_path=str(instance.resolve()), instance_relative_config=True)
    app.json = StrictJSONProvider(app)
    app.session_interface = NoSessionInterface()
    _configure(app, cfg, package_dir)
    app.extensions["b2f_package"] = load_package(package_dir)
    _check_consent(app, package_dir)
    db.init_app(app)
    _trust_proxies(app)
    for blueprint in (participant.bp, api.bp, media.bp, admin.bp, openapi.bp):
        app.register_blueprint(blueprint)
    _install_handlers(app)
    return app
