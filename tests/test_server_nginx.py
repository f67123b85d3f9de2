"""A real nginx in front of the HIT server (``study.server.nginx_conf``): the package's media served
by nginx itself (Range, immutable caching, only content-hashed names), everything else proxied."""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import requests
from conftest import require
from nginx_support import can_start, running_nginx

from study.server.nginx_conf import NginxSite, server_block, standalone_config

pytest_plugins = ("server_fixtures",)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def app_server(package_dir: Path, tmp_path: Path):
    """``b2f study serve`` on SQLite, logging each request it answers to a file."""
    port, log = _free_port(), tmp_path / "app.log"
    cmd = [sys.executable, "-c", "import sys; from toolkit.cli import main; sys.exit(main())", "study", "serve",
           str(package_dir), "--db", f"sqlite:///{tmp_path / 'db.sqlite3'}", "--port", str(port),
           "--secret", "nginx-secret", "--instance", str(tmp_path / "instance")]
    with open(log, "w") as fh:
        proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            try:
                requests.get(f"http://127.0.0.1:{port}/local", timeout=5, allow_redirects=False)
                break
            except requests.RequestException:
                time.sleep(0.1)
        try:
            yield f"127.0.0.1:{port}", log
        finally:
            proc.terminate()
            proc.wait(20)


def _video(package_dir: Path) -> Path:
    return sorted((package_dir / "videos").glob("*.mp4"))[0]


def test_media_come_from_nginx_with_range_and_immutable_caching(package_dir, app_server):
    require(*can_start())
    upstream, app_log = app_server
    video = _video(package_dir)
    data = video.read_bytes()
    with running_nginx(package_dir, [upstream]) as (base, _proc, _prefix):
        full = requests.get(f"{base}/media/videos/{video.name}", timeout=10)
        assert full.status_code == 200 and full.content == data
        assert full.headers["Content-Type"] == "video/mp4"
        assert "immutable" in full.headers["Cache-Control"] and "max-age=604800" in full.headers["Cache-Control"]
        assert full.headers["Accept-Ranges"] == "bytes" and full.headers["ETag"]
        part = requests.get(f"{base}/media/videos/{video.name}", headers={"Range": "bytes=100-199"}, timeout=10)
        assert part.status_code == 206 and part.content == data[100:200]
        assert part.headers["Content-Range"] == f"bytes 100-199/{len(data)}"
        again = requests.get(f"{base}/media/videos/{video.name}", headers={"If-None-Match": full.headers["ETag"]},
                             timeout=10)
        assert again.status_code == 304
        for bad in ("/media/videos/../manifest.json", "/media/manifest.json", "/media/instance/secret_key",
                    f"/media/videos/{video.name[:20]}.mp4", f"/media/posters/{video.stem}.mp4x"):
            assert requests.get(f"{base}{bad}", timeout=10).status_code == 404, bad
        # the participant's API goes through to the app (and only that reaches it)
        entry = requests.get(f"{base}/?local=via-nginx", allow_redirects=False, timeout=10)
        assert entry.status_code == 302 and entry.headers["Location"].startswith("/s/")
    assert "/media/" not in app_log.read_text()
    assert "GET /?local=via-nginx" in app_log.read_text()


def test_the_site_refuses_what_nginx_could_not_serve(package_dir, tmp_path):
    with pytest.raises(ValueError, match="host:port"):
        NginxSite(package_dir=package_dir, upstreams=["localhost"])
    with pytest.raises(ValueError, match="at least one"):
        NginxSite(package_dir=package_dir, upstreams=[])
    with pytest.raises(FileNotFoundError, match="not a study package"):
        server_block(NginxSite(package_dir=tmp_path, upstreams=["127.0.0.1:8000"]))
    site = NginxSite(package_dir=package_dir, upstreams=["127.0.0.1:8001", "127.0.0.1:8002"])
    block = server_block(site)
    assert block.count("server 127.0.0.1:800") == 2 and "non_idempotent" in block
    assert f"alias {package_dir.resolve()}/$1/$2;" in block
    conf = standalone_config(site, tmp_path)
    assert f"pid {tmp_path.resolve() / 'nginx.pid'};" in conf and "video/mp4 mp4;" in conf


def test_nginx_config_command_writes_a_site_nginx_accepts(package_dir, tmp_path, capsys):
    require(*can_start())
    from nginx_support import nginx_binary

    from study.server.cli import nginx_config_main

    site = tmp_path / "study.conf"
    assert nginx_config_main([str(package_dir), "--listen", "127.0.0.1:18080", "--server-name", "study.test",
                              "--upstream", "127.0.0.1:8001", "--upstream", "127.0.0.1:8002",
                              "--out", str(site)]) == 0
    text = site.read_text()
    assert "server 127.0.0.1:8001" in text and "server 127.0.0.1:8002" in text and "server_name study.test;" in text
    conf = tmp_path / "nginx.conf"  # the site included in an http block, as in /etc/nginx/sites-enabled/
    conf.write_text(f"pid {tmp_path / 'nginx.pid'};\nerror_log {tmp_path / 'error.log'};\n"
                    f"events {{}}\nhttp {{\n    include {site};\n}}\n")
    check = subprocess.run([nginx_binary(), "-t", "-p", str(tmp_path), "-c", str(conf)], capture_output=True, text=True)
    assert check.returncode == 0, check.stderr
    with pytest.raises(ValueError, match="ends TLS"):
        nginx_config_main([str(package_dir)])  # the default listen is 443 ssl: a certificate is needed
