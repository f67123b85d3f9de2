"""Fault test: the server process is killed with SIGKILL while participants are answering, then
restarted; every acknowledged answer is in the database and every participant resumes and finishes
(SQLite and PostgreSQL)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import requests
from itsdangerous import URLSafeSerializer
from sqlalchemy import create_engine, select
from sqlalchemy.orm import Session

from study.server.models import Answer
from study.simulate.http_participant import SimulatedParticipant

pytest_plugins = ("server_fixtures",)
N_PARTICIPANTS = 6


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _serve(package_dir: Path, db_url: str, port: int, instance: Path) -> subprocess.Popen:
    cmd = [sys.executable, "-c", "import sys; from toolkit.cli import main; sys.exit(main())", "study", "serve",
           str(package_dir), "--db", db_url, "--port", str(port), "--secret", "fault-secret",
           "--instance", str(instance)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        try:
            requests.get(f"http://127.0.0.1:{port}/local", timeout=5, allow_redirects=False)
            return proc
        except requests.RequestException:
            time.sleep(0.1)
    proc.kill()
    raise RuntimeError("the study server did not start")


def _held(db_url: str) -> set[tuple[str, int, str, str]]:
    engine = create_engine(db_url)
    try:
        with Session(engine) as s:
            return set(s.execute(select(Answer.participant_id, Answer.trial, Answer.question, Answer.response)).all())
    finally:
        engine.dispose()


def test_sigkill_mid_run_loses_nothing(package_dir, db_url, tmp_path):
    port = _free_port()
    base = f"http://127.0.0.1:{port}"
    server = _serve(package_dir, db_url, port, tmp_path / "instance")
    clients = []
    try:
        def slow(trial, question, scale, rng):  # noqa: ANN001, ANN202 - keeps the run going past the kill
            time.sleep(0.02)
            return rng.choice(scale)

        clients = [SimulatedParticipant(f"{base}/?local=fault-{i}", policy=slow, seed=i, retries=400,
                                        retry_wait_s=0.05, duplicate_every=7) for i in range(N_PARTICIPANTS)]
        threads = [threading.Thread(target=c.run, daemon=True) for c in clients]
        for t in threads:
            t.start()
        deadline = time.monotonic() + 30
        while sum(len(c.result.answers) if c.result else 0 for c in clients) < 20:
            assert time.monotonic() < deadline, "participants made no progress"
            time.sleep(0.02)
        os.kill(server.pid, signal.SIGKILL)
        server.wait(10)
        acked = {(c.result.participant_url, k, v) for c in clients if c.result for k, v in c.result.answers.items()}
        held_after_kill = _held(db_url)
        assert 20 <= len(acked) < N_PARTICIPANTS * 30  # the kill really came mid-run
        time.sleep(0.3)  # clients keep retrying against the dead port
        server = _serve(package_dir, db_url, port, tmp_path / "instance")
        for t in threads:
            t.join(60)
        assert all(c.result and c.result.completed for c in clients), [c.result for c in clients]
        # every answer acknowledged before the kill was already durable, and at the end the server
        # holds exactly what the participants were told was stored: no loss, no duplicate
        signer = URLSafeSerializer("fault-secret", salt="b2f-participant")  # the --secret above

        def rows(url: str, answers: dict) -> set:  # noqa: ANN202
            pid = signer.loads(url.rstrip("/").rsplit("/", 1)[1])
            return {(pid, trial, q, r) for (trial, q), r in answers.items()}

        acked_rows = set().union(*(rows(url, dict((k, v) for (u, k, v) in acked if u == url))
                                   for url in {u for u, _, _ in acked}))
        assert acked_rows <= held_after_kill
        final_rows = set().union(*(rows(c.result.participant_url, c.result.answers) for c in clients))
        held_final = _held(db_url)
        assert held_final == final_rows and len(held_final) == N_PARTICIPANTS * 30
        # a participant who comes back through the entry link resumes their own (finished) session
        again = requests.get(f"{base}/?local=fault-0", timeout=5)
        assert again.url.startswith(clients[0].result.participant_url) and again.url.endswith("/complete")
    finally:
        server.kill()
        server.wait(10)
