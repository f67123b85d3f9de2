"""Load benchmark of the HIT server: N simulated participants at once through the JSON API against
gunicorn with several workers, on SQLite and on PostgreSQL (a throwaway local cluster).

Checks zero lost and zero duplicated answers (every acknowledged answer is in the database exactly
once; every n-th answer is deliberately resent) and prints p50/p99 request latency and throughput.
Loopback only; every loop is bounded by timeouts.

    .venv/bin/python bench/bench_server.py --participants 200 --workers 4 --db both
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import requests
from sqlalchemy import create_engine, func, select
from sqlalchemy.orm import Session

from study.server.models import Answer, Participant
from study.simulate.http_participant import SimulatedParticipant
from study.simulate.policies import uniform

REPO = Path(__file__).resolve().parents[1]


def _load(name: str):  # noqa: ANN202 - a helper module of the tests (package factory, PG cluster)
    spec = importlib.util.spec_from_file_location(name, REPO / "tests" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


#: gunicorn access-log line of ``bench_load.py``'s server-side times: method, path, status, microseconds
ACCESS_FORMAT = "%(m)s %(U)s %(s)s %(D)s"


def _gunicorn(package: Path, db_url: str, workers: int, threads: int, instance: Path,
              access_log: Path | None = None, *, app_spec: str = "study.server:create_app()",
              extra_env: dict[str, str] | None = None, probe: str = "/local",
              keep_alive_s: int | None = None) -> tuple[subprocess.Popen, str]:
    """Start a gunicorn master (in its own process group, so the whole instance can be killed).
    ``keep_alive_s``: gunicorn's ``--keep-alive`` (behind nginx: longer than nginx keeps an idle
    upstream connection, so nginx never reuses one gunicorn has just closed)."""
    port = _free_port()
    env = dict(os.environ, B2F_STUDY_PACKAGE=str(package), B2F_STUDY_DB=db_url, B2F_STUDY_SECRET="bench-secret",
               B2F_STUDY_INSTANCE=str(instance), **(extra_env or {}))
    exe = shutil.which("gunicorn", path=str(Path(sys.executable).parent)) or "gunicorn"
    proc = subprocess.Popen([exe, "-w", str(workers), "-k", "gthread", "--threads", str(threads),
                             "-b", f"127.0.0.1:{port}", "--backlog", "2048", "--log-level", "warning",
                             *(["--keep-alive", str(keep_alive_s)] if keep_alive_s else []),
                             *(["--access-logfile", str(access_log), "--access-logformat", ACCESS_FORMAT]
                               if access_log else []),
                             app_spec], env=env, start_new_session=True)
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            requests.get(f"{base}{probe}", timeout=5, allow_redirects=False)
            return proc, base
        except requests.RequestException:
            time.sleep(0.2)
    proc.kill()
    raise RuntimeError("gunicorn did not start")


def held_answers(db_url: str) -> tuple[set, int, list]:
    """Answers held ``(participant, trial, question, response)``, the row count, and the
    ``(participant, trial, question)`` groups stored more than once (duplicates)."""
    engine = create_engine(db_url)
    with Session(engine) as s:
        held = set(s.execute(select(Answer.participant_id, Answer.trial, Answer.question, Answer.response)).all())
        n = s.scalar(select(func.count()).select_from(Answer))
        dups = s.execute(select(Answer.participant_id, Answer.trial, Answer.question)
                         .group_by(Answer.participant_id, Answer.trial, Answer.question).having(func.count() > 1)).all()
    engine.dispose()
    return held, n, dups


def run_backend(name: str, db_url: str, package: Path, args: argparse.Namespace, tmp: Path) -> dict:
    subprocess.run([sys.executable, "-c", "import sys; from toolkit.cli import main; sys.exit(main())",
                    "study", "init-db", "--db", db_url], check=True, capture_output=True)
    proc, base = _gunicorn(package, db_url, args.workers, args.threads, tmp / f"instance-{name}")
    try:
        clients = [SimulatedParticipant(f"{base}/?local=bench-{name}-{i}", policy=uniform, seed=i,
                                        duplicate_every=args.duplicate_every, timeout_s=60)
                   for i in range(args.participants)]
        barrier = threading.Barrier(len(clients))
        errors: list[str] = []

        def go(c: SimulatedParticipant) -> None:
            barrier.wait()
            try:
                c.run()
            except Exception as exc:  # noqa: BLE001 - counted and reported
                errors.append(repr(exc))

        threads = [threading.Thread(target=go, args=(c,), daemon=True) for c in clients]
        t0 = time.perf_counter()
        for t in threads:
            t.start()
        for t in threads:
            t.join(args.timeout_s)
        wall = time.perf_counter() - t0
    finally:
        proc.terminate()
        proc.wait(30)
    held, n_rows, dup_groups = held_answers(db_url)
    engine = create_engine(db_url)
    with Session(engine) as s:
        experiments = dict(s.execute(select(Participant.experiment, func.count()).group_by(Participant.experiment)).all())
    engine.dispose()
    from itsdangerous import URLSafeSerializer

    signer = URLSafeSerializer("bench-secret", salt="b2f-participant")
    acked = set()
    for c in clients:
        if c.result is None:
            continue
        pid = signer.loads(c.result.participant_url.rstrip("/").rsplit("/", 1)[1])
        acked |= {(pid, t, q, r) for (t, q), r in c.result.answers.items()}
    lat = sorted(x for c in clients if c.result for x in c.result.latencies_s)
    return {
        "backend": name, "participants": len(clients),
        "completed": sum(bool(c.result and c.result.completed) for c in clients), "errors": len(errors),
        "first_error": errors[0] if errors else "", "acked": len(acked), "rows": n_rows,
        "lost": len(acked - held), "unacked_rows": len(held - acked), "duplicated": len(dup_groups),
        "requests": len(lat), "wall_s": wall, "p50_ms": 1000 * statistics.median(lat) if lat else float("nan"),
        "p99_ms": 1000 * lat[int(0.99 * (len(lat) - 1))] if lat else float("nan"),
        "req_per_s": len(lat) / wall, "answers_per_s": n_rows / wall, "experiments": experiments,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", type=int, default=200)
    parser.add_argument("--workers", type=int, default=4, help="gunicorn worker processes")
    parser.add_argument("--threads", type=int, default=4, help="threads per gunicorn worker (gthread)")
    parser.add_argument("--db", choices=["sqlite", "postgres", "both"], default="both")
    parser.add_argument("--duplicate-every", type=int, default=5, help="resend every n-th answer")
    parser.add_argument("--timeout-s", type=float, default=600)
    parser.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = parser.parse_args(argv)
    factory, pg = _load("study_package_factory"), _load("pg_cluster")
    ffmpeg = shutil.which("ffmpeg")
    if ffmpeg is None:
        raise SystemExit("ffmpeg is needed to build the benchmark package")
    results = []
    with tempfile.TemporaryDirectory(prefix="b2f-bench-") as tmpdir:
        tmp = Path(tmpdir)
        package = factory.write_package(tmp / "package", ffmpeg)
        if args.db in ("sqlite", "both"):
            results.append(run_backend("sqlite", f"sqlite:///{tmp / 'bench.sqlite3'}", package, args, tmp))
        if args.db in ("postgres", "both"):
            ok, why = pg.can_start()
            if not ok:
                print(f"postgres skipped: {why}")
            else:
                with pg.throwaway_cluster() as admin:
                    url = pg.create_database(admin, "bench")
                    results.append(run_backend("postgres", url, package, args, tmp))
    print(f"\n{args.participants} simulated participants at once, gunicorn -w {args.workers} "
          f"--threads {args.threads}, every {args.duplicate_every}th answer resent")
    cols = ["backend", "completed", "errors", "acked", "rows", "lost", "duplicated", "requests", "wall_s",
            "p50_ms", "p99_ms", "req_per_s", "answers_per_s"]
    print(" ".join(f"{c:>13}" for c in cols))
    for r in results:
        print(" ".join(f"{r[c]:>13.1f}" if isinstance(r[c], float) else f"{r[c]!s:>13}" for c in cols))
        print(f"{'':>13} balance {r['experiments']}  {r['first_error'][:200]}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"args": vars(args) | {"json": str(args.json)}, "results": results}, indent=2, default=str))
    bad = [r for r in results if r["lost"] or r["duplicated"] or r["errors"] or r["completed"] != r["participants"]]
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
