"""The server room's commands: ``b2f study serve`` (:func:`serve_main`), ``b2f study init-db``
(:func:`init_db_main`), ``b2f study export`` (:func:`export_main`) and ``b2f study nginx-config``
(:func:`nginx_config_main`)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from study.server.app import DEFAULTS, create_app
from study.server.db import init_db, make_engine
from study.server.export import default_db_url, export_responses
from study.server.nginx_conf import NginxSite, server_block

SERVE_DOC = ("``b2f study serve DIR``: serve a study package with Flask's threaded server (pilots only;\n"
             "docs/deploy.md has the production recipe with gunicorn and PostgreSQL).")
INIT_DB_DOC = ("``b2f study init-db``: create the study database's tables, or upgrade an older database "
               "(idempotent).")
EXPORT_DOC = "``b2f study export``: the study database to ``responses.csv`` in the analysis schema."


def _serve_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="b2f study serve", description=SERVE_DOC.splitlines()[0])
    parser.add_argument("package", help="built study package folder (with manifest.json)")
    parser.add_argument("--db", help="database URL (default: sqlite in DIR/instance/study.sqlite3)")
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=5000)
    parser.add_argument("--secret", help="signing secret (default: created once in DIR/instance)")
    parser.add_argument("--admin-secret", help="password of the /admin pages (default: admin off)")
    parser.add_argument("--instance", help="instance folder (default: DIR/instance)")
    parser.add_argument("--turk-submit-host", action="append", default=[],
                        help="extra allowed turkSubmitTo origin, e.g. http://127.0.0.1:8001 (tests)")
    parser.add_argument("--pilot", action="store_true",
                        help="every new participant is a pilot (left out of b2f study export)")
    return parser


def serve_links(base: str, allow_local: bool) -> list[str]:
    """The lines ``serve`` prints after its address: the links that open the study (the bare
    address answers 400 ``missing_id``: a participant arrives with the ids of a platform)."""
    lines = []
    if allow_local:
        lines.append(f"open {base}/local in a browser to take part (a new local participant each time)")
    lines.append(f"platform links carry their ids, e.g. {base}/?PROLIFIC_PID=...&STUDY_ID=...&SESSION_ID=... "
                 "(docs/participant_api.md)")
    return lines


def serve_main(argv: Sequence[str] | None = None) -> int:
    """``b2f study serve DIR``: refuses what ``create_app`` refuses (an incomplete consent of a
    package not built as a pilot), with the same message."""
    args = _serve_parser().parse_args(argv)
    manifest_path = Path(args.package) / "manifest.json"
    if not manifest_path.is_file():
        raise FileNotFoundError(f"{manifest_path}: not a study package")
    config: dict = {"PACKAGE_DIR": args.package}
    for key, value in (("DATABASE_URL", args.db), ("SECRET_KEY", args.secret),
                       ("ADMIN_SECRET", args.admin_secret), ("INSTANCE_PATH", args.instance)):
        if value:
            config[key] = value
    if args.pilot:
        config["PILOT"] = True
    if args.turk_submit_host:
        config["TURK_SUBMIT_HOSTS"] = [*DEFAULTS["TURK_SUBMIT_HOSTS"], *args.turk_submit_host]
    app = create_app(config)
    base = f"http://{args.host}:{args.port}"
    print(f"serving {app.extensions['b2f_package'].study_id} on {base}/ "
          f"(database {app.config['DATABASE_URL']})", flush=True)
    for line in serve_links(base, bool(app.config["ALLOW_LOCAL"])):
        print(line, flush=True)
    app.run(host=args.host, port=args.port, threaded=True, use_reloader=False)
    return 0


def init_db_main(argv: Sequence[str] | None = None) -> int:
    """``b2f study init-db --db URL``: an older database gets the columns added since it was created
    (``ALTER TABLE ... ADD COLUMN``, nullable; see ``study.server.db``); nothing is dropped."""
    parser = argparse.ArgumentParser(prog="b2f study init-db", description=INIT_DB_DOC)
    parser.add_argument("--db", required=True, help="database URL (sqlite:///path, postgresql+psycopg2://...)")
    args = parser.parse_args(argv)
    engine = make_engine(args.db)
    try:
        added = init_db(engine)
    finally:
        engine.dispose()
    if added:
        print("upgraded: added columns " + ", ".join(added))
    print(f"tables ready in {engine.url.render_as_string(hide_password=True)}")
    return 0


def export_main(argv: Sequence[str] | None = None) -> int:
    """``b2f study export [DIR] [--db URL] --out responses.csv``."""
    parser = argparse.ArgumentParser(prog="b2f study export", description=EXPORT_DOC)
    parser.add_argument("package", nargs="?", help="study package folder (its instance/study.sqlite3)")
    parser.add_argument("--db", help="database URL (sqlite:///..., postgresql+psycopg2://...)")
    parser.add_argument("--study", help="only this study id (default: every study in the database)")
    parser.add_argument("--out", required=True, help="output responses.csv")
    parser.add_argument("--events", help="also write every event (problem reports included) to this CSV")
    parser.add_argument("--include-pilot", action="store_true", help="include pilot participants (default: left out)")
    args = parser.parse_args(argv)
    if not args.db and not args.package:
        parser.error("give a package folder or --db URL")
    url = args.db or default_db_url(args.package)
    n = export_responses(url, args.out, study=args.study, include_pilot=args.include_pilot, events=args.events)
    print(f"wrote {n} answers to {args.out}" + (f" and the events to {args.events}" if args.events else "")
          + ("" if args.include_pilot else " (pilot participants left out)"))
    return 0


NGINX_DOC = ("``b2f study nginx-config DIR``: the nginx site of a study: the package's media served by nginx, "
             "the rest proxied to the app instances (docs/deploy.md).")


def nginx_config_main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="b2f study nginx-config", description=NGINX_DOC.splitlines()[0])
    parser.add_argument("package", help="built study package folder (with manifest.json)")
    parser.add_argument("--upstream", action="append", default=[], metavar="HOST:PORT",
                        help="an app instance (gunicorn -b HOST:PORT); repeat for several (default 127.0.0.1:8000)")
    parser.add_argument("--listen", default="443 ssl", help="nginx's listen value (default: '443 ssl')")
    parser.add_argument("--server-name", default="_", help="nginx's server_name, e.g. study.example.org")
    parser.add_argument("--tls-cert", type=Path, help="certificate (fullchain PEM) when nginx ends TLS")
    parser.add_argument("--tls-key", type=Path, help="its private key")
    parser.add_argument("--max-age", type=int, default=DEFAULTS["VIDEO_MAX_AGE_S"],
                        help="cache lifetime of the media in seconds (default: the app's VIDEO_MAX_AGE_S)")
    parser.add_argument("--out", type=Path, help="write here (default: print)")
    args = parser.parse_args(argv)
    if "ssl" in args.listen.split() and args.tls_cert is None:
        raise ValueError(f"--listen {args.listen!r} ends TLS: give --tls-cert and --tls-key, or --listen 80")
    site = NginxSite(package_dir=Path(args.package), upstreams=args.upstream or ["127.0.0.1:8000"],
                     listen=args.listen, server_name=args.server_name, media_max_age_s=args.max_age,
                     tls_certificate=args.tls_cert, tls_certificate_key=args.tls_key)
    text = server_block(site)
    if args.out is None:
        print(text, end="")
    else:
        args.out.write_text(text)
        print(f"wrote {args.out} (include it in nginx's http block; 'nginx -t' checks it)")
    return 0
