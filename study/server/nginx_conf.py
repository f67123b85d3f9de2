"""nginx in front of the HIT server: the package's media served by nginx, the rest proxied to one
or more app instances (docs/deploy.md).

The ``/media/`` files of a package are public, content-hashed and immutable (the name is the
file's sha256), so nginx serves them straight from the package folder with Range requests, ETags
and ``Cache-Control: immutable`` — no app worker spends CPU on a video. Only names of the form
``videos|posters/<64 hex>.<ext>`` are served (the manifest lists nothing else there; the instance
folder with the database and the secret is never reachable). Everything else goes to the
``upstream`` of app instances; a request whose instance fails (refused, reset, 502/503) is passed
to the next one, POSTs included, because every POST of the participant API is idempotent (answers
and events by their key; device, consent, start and complete are state transitions).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

#: the media names a package holds (study.package writes nothing else under videos/ and posters/)
MEDIA_PATTERN = r"^/media/(videos|posters)/([0-9a-f]{64}\.(mp4|webm|jpg|png))$"
MEDIA_TYPES = {"video/mp4": "mp4", "video/webm": "webm", "image/jpeg": "jpg", "image/png": "png"}


@dataclass(frozen=True)
class NginxSite:
    """One study behind nginx.

    Parameters
    ----------
    package_dir : the built study package (its ``videos/`` and ``posters/`` are served).
    upstreams : ``host:port`` of each app instance (a gunicorn master each).
    listen : nginx's ``listen`` value, e.g. ``"443 ssl"`` or ``"127.0.0.1:8080"``.
    server_name : nginx's ``server_name``.
    media_max_age_s : the media's cache lifetime (the app's ``VIDEO_MAX_AGE_S``).
    tls_certificate, tls_certificate_key : PEM paths when ``listen`` ends TLS here.
    """

    package_dir: Path
    upstreams: Sequence[str]
    listen: str = "127.0.0.1:8080"
    server_name: str = "_"
    media_max_age_s: int = 7 * 24 * 3600
    tls_certificate: Path | None = None
    tls_certificate_key: Path | None = None
    extra: Sequence[str] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        if not self.upstreams:
            raise ValueError("nginx site: at least one app instance (host:port) is needed")
        for up in self.upstreams:
            host, _, port = str(up).rpartition(":")
            if not host or not port.isdigit():
                raise ValueError(f"nginx site: upstream {up!r} is not host:port")
        if (self.tls_certificate is None) != (self.tls_certificate_key is None):
            raise ValueError("nginx site: give both the TLS certificate and its key, or neither")


def _media_root(package_dir: Path) -> str:
    root = Path(package_dir).resolve()
    if not (root / "manifest.json").is_file():
        raise FileNotFoundError(f"{root / 'manifest.json'}: not a study package")
    if any(c in str(root) for c in ' ";{}$'):
        raise ValueError(f"{root}: the package path must not contain spaces, quotes, braces or $ for nginx")
    return str(root)


def server_block(site: NginxSite) -> str:
    """The ``upstream`` and ``server`` blocks for the ``http`` context (e.g. a file in
    ``/etc/nginx/sites-enabled/``)."""
    root = _media_root(site.package_dir)
    servers = "\n".join(f"    server {up} max_fails=1 fail_timeout=5s;" for up in site.upstreams)
    tls = ""
    if site.tls_certificate is not None:
        tls = (f"    ssl_certificate     {Path(site.tls_certificate).resolve()};\n"
               f"    ssl_certificate_key {Path(site.tls_certificate_key).resolve()};\n")
    extra = "".join(f"    {line}\n" for line in site.extra)
    return f"""upstream b2f_study_app {{
{servers}
    keepalive 32;
}}

server {{
    listen {site.listen};
    server_name {site.server_name};
{tls}    client_max_body_size 64k;
{extra}
    # the package's videos and posters: content-hashed names, so cached as immutable
    location ~ "{MEDIA_PATTERN}" {{
        alias {root}/$1/$2;
        add_header Cache-Control "public, max-age={site.media_max_age_s}, immutable" always;
        add_header X-Content-Type-Options nosniff always;
    }}
    location /media/ {{
        return 404;
    }}

    location / {{
        proxy_pass http://b2f_study_app;
        proxy_http_version 1.1;
        proxy_set_header Connection "";
        proxy_set_header Host $host;
        proxy_set_header X-Forwarded-For $proxy_add_x_forwarded_for;
        proxy_set_header X-Forwarded-Proto $scheme;
        proxy_set_header X-Forwarded-Host $host;
        proxy_set_header X-Forwarded-Port $server_port;
        proxy_read_timeout 60s;
        # an instance that is down or fails: the next one answers (every participant POST is idempotent)
        proxy_next_upstream error timeout http_502 http_503 non_idempotent;
        proxy_next_upstream_tries 3;
    }}
}}
"""


def standalone_config(site: NginxSite, prefix: Path, *, workers: int = 1, user: str | None = None,
                      access_log: Path | None = None) -> str:
    """A whole ``nginx.conf`` that runs without the system's files (tests, benchmarks, a study on
    a machine without a system nginx): pid, logs and temporary folders under ``prefix``.
    ``user``: the worker processes' user when nginx starts as root."""
    prefix = Path(prefix).resolve()
    temps = "\n".join(f"    {name}_temp_path {prefix / ('tmp_' + name)};"
                      for name in ("client_body", "proxy", "fastcgi", "uwsgi", "scgi"))
    types = "\n".join(f"        {mime} {ext};" for mime, ext in MEDIA_TYPES.items())
    log = f"access_log {access_log} combined;" if access_log else "access_log off;"
    block = "\n".join(f"    {line}" if line else "" for line in server_block(site).splitlines())
    return f"""{f"user {user};" if user else ""}
worker_processes {workers};
pid {prefix / 'nginx.pid'};
error_log {prefix / 'error.log'} warn;

events {{
    worker_connections 4096;
}}

http {{
{temps}
    types {{
{types}
    }}
    default_type application/octet-stream;
    sendfile on;
    tcp_nopush on;
    keepalive_timeout 65;
    {log}

{block}
}}
"""
