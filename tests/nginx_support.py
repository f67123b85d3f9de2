"""A real nginx for tests and benchmarks (Debian's package, started in a temporary prefix).

As root the worker processes run as root too (the test folders are private to root); otherwise as
the current user. The configuration is the toolkit's own (``study.server.nginx_conf``).
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from study.server.nginx_conf import NginxSite, standalone_config


def nginx_binary() -> str | None:
    return shutil.which("nginx") or next((p for p in ("/usr/sbin/nginx",) if Path(p).is_file()), None)


def can_start() -> tuple[bool, str]:
    if nginx_binary() is None:
        return False, "no nginx binary (Debian: apt install nginx; scripts/install.sh installs it as root)"
    return True, ""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for_port(port: int, timeout_s: float = 20.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.05)
    raise RuntimeError(f"nothing listens on 127.0.0.1:{port} after {timeout_s:g} s")


@contextmanager
def running_nginx(package_dir: Path, upstreams: list[str], *, workers: int = 1,
                  access_log: bool = False) -> Iterator[tuple[str, subprocess.Popen, Path]]:
    """Start nginx for ``package_dir`` in front of ``upstreams``; yields ``(base URL, process,
    prefix folder)``; stopped (gracefully, then killed) on exit."""
    exe = nginx_binary()
    assert exe is not None, can_start()[1]
    prefix = Path(tempfile.mkdtemp(prefix="b2f-nginx-"))
    port = free_port()
    site = NginxSite(package_dir=Path(package_dir), upstreams=upstreams, listen=f"127.0.0.1:{port}")
    conf = prefix / "nginx.conf"
    conf.write_text(standalone_config(site, prefix, workers=workers, user="root" if os.geteuid() == 0 else None,
                                      access_log=prefix / "access.log" if access_log else None))
    check = subprocess.run([exe, "-t", "-q", "-p", str(prefix), "-c", str(conf)], capture_output=True, text=True)
    if check.returncode:
        raise RuntimeError(f"nginx refused {conf}: {check.stderr.strip()}")
    proc = subprocess.Popen([exe, "-p", str(prefix), "-c", str(conf), "-g", "daemon off;"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # errors: prefix/error.log
    try:
        wait_for_port(port)
        yield f"http://127.0.0.1:{port}", proc, prefix
    finally:
        proc.send_signal(signal.SIGQUIT)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)
        shutil.rmtree(prefix, ignore_errors=True)
