"""Entries that do not queue, and scale-out with an instance killed (docs/deploy.md, "Scale-out").

1. **Entry burst**: ``--burst`` entries spread evenly over ``--burst-s`` seconds against one app
   instance (SQLite) and against three instances behind nginx (PostgreSQL); reported: the worker-side
   p50/p95/p99 of ``GET /`` (gunicorn's access log) and the experiments' fill (max − min).
2. **Three instances, one killed**: three gunicorn masters on their own ports behind one nginx
   ``upstream`` on one PostgreSQL; the locust scenario (``bench/locust_participant.py``) with
   ``--participants`` spread over them at ``--pace``; at ``--kill-at-s`` one instance (its master and
   its workers) gets SIGKILL and nginx carries its participants on the others. Required: 0 lost,
   0 duplicated, no worker with two participations, balanced experiments, every participant completed.

Loopback only; every step is bounded by timeouts. Exit code 1 when a requirement fails.

    .venv/bin/python bench/bench_scaleout.py --burst 300 --burst-s 30 --participants 300 --pace 1
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import bench_load
import bench_server
import requests
from sqlalchemy import create_engine, func, select
from sqlalchemy.orm import Session

from study.server.lifecycle import Status
from study.server.models import Participant, Slot

REPO = Path(__file__).resolve().parents[1]
BURST_P99_MS = 100.0


def start_instances(n: int, package: Path, db_url: str, args: argparse.Namespace,
                    tmp: Path) -> list[tuple[subprocess.Popen, str, Path]]:
    """``n`` gunicorn masters (own ports, own instance folders, one secret and database)."""
    out = []
    tmp.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        log = tmp / f"access-{i}.log"
        proc, base = bench_server._gunicorn(package, db_url, args.workers, args.threads, tmp / f"instance-{i}",
                                            access_log=log, extra_env={"B2F_PROXY_FIX": "1"})
        out.append((proc, base, log))
    return out


def stop(instances: list[tuple[subprocess.Popen, str, Path]]) -> None:
    for proc, _base, _log in instances:
        if proc.poll() is None:
            proc.terminate()
    for proc, _base, _log in instances:
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)


def kill_instance(proc: subprocess.Popen) -> None:
    """SIGKILL to the instance's master and every worker (its process group)."""
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(30)


def burst(base: str, n: int, seconds: float, prefix: str) -> dict:
    """``n`` entries at even intervals over ``seconds`` (each its own connection, as browsers do)."""
    t0 = time.monotonic()

    def enter(i: int) -> int:
        time.sleep(max(0.0, t0 + i * seconds / n - time.monotonic()))
        return requests.get(f"{base}/?local={prefix}-{i}", allow_redirects=False, timeout=60).status_code

    with ThreadPoolExecutor(max_workers=32) as pool:
        codes = Counter(pool.map(enter, range(n)))
    return {"entries": n, "seconds": seconds, "codes": dict(codes), "wall_s": time.monotonic() - t0}


def entry_times(logs: list[Path], offsets: list[int]) -> dict:
    """Worker-side p50/p95/p99 of ``GET entry`` over every instance's access log, from ``offsets`` on."""
    ms = [t for log, off in zip(logs, offsets, strict=True) if log.exists()
          for t in bench_load.request_times(log, off).get("GET entry", [])]
    return bench_load.percentiles(ms) if ms else {"n": 0}


def database_checks(db_url: str, prefix: str) -> dict:
    """Fill per experiment, workers with two participations, completed participants of ``prefix``."""
    engine = create_engine(db_url)
    with Session(engine) as s:
        fill = dict(s.execute(select(Participant.experiment, func.count()).group_by(Participant.experiment)).all())
        twice = s.execute(select(Participant.worker_pk).group_by(Participant.study, Participant.worker_pk)
                          .having(func.count() > 1)).all()
        mine = s.execute(select(Participant.status).where(Participant.assignment_id.like(f"local-{prefix}%"))).all()
        # every participant here fills a slot: each must hold exactly one (a slot taken twice leaves one without)
        unslotted = s.scalar(select(func.count()).select_from(Participant).where(
            Participant.id.not_in(select(Slot.participant_id).where(Slot.participant_id.is_not(None)))))
    engine.dispose()
    return {"fill": fill, "fill_spread": max(fill.values()) - min(fill.values()) if fill else 0,
            "workers_twice": len(twice), "participants": len(mine), "without_slot": unslotted,
            "completed": sum(1 for (st,) in mine if st >= int(Status.COMPLETED))}


def run_participants(base: str, args: argparse.Namespace, tmp: Path, victim: subprocess.Popen | None) -> dict:
    """The locust scenario against ``base``; ``victim`` is SIGKILLed ``--kill-at-s`` into the run."""
    acks, prefix = tmp / "acks.jsonl", tmp / "locust"
    env = dict(os.environ, B2F_PACE=str(args.pace), B2F_USERS=str(args.participants), B2F_ACK_FILE=str(acks),
               B2F_RESEND_EVERY="5", B2F_ENTRY_PREFIX="scale")
    exe = shutil.which("locust", path=str(Path(sys.executable).parent)) or "locust"
    spawn = args.participants / args.arrival_s * args.pace
    cmd = [exe, "-f", str(bench_load.LOCUSTFILE), "--headless", "-u", str(args.participants), "-r", f"{spawn:g}",
           "-H", base, "--csv", str(prefix), "--only-summary", "--loglevel", "WARNING",
           "--run-time", f"{int(args.run_time_s)}s", "--stop-timeout", "30", "--exit-code-on-error", "0"]
    killed_at = None
    if victim is not None:
        timer = threading.Timer(args.kill_at_s, kill_instance, args=(victim,))
        timer.start()
    t0 = time.monotonic()
    with open(prefix.with_suffix(".log"), "w") as err:
        subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, stderr=err, timeout=args.run_time_s + 120)
    if victim is not None:
        timer.cancel()
        killed_at = args.kill_at_s if victim.poll() is not None else None
    return {"wall_s": time.monotonic() - t0, "acked": bench_load._acked(acks), "stats": bench_load._stats(prefix),
            "killed_at_s": killed_at}


def _held(db_url: str) -> tuple[set, list]:
    held, _n, dups = bench_server.held_answers(db_url)
    return held, dups


def burst_phase(name: str, base: str, logs: list[Path], db_url: str, args: argparse.Namespace) -> dict:
    # a running server: every worker has served a few entries (its first request loads templates,
    # compiles statements and opens connections, hundreds of ms that are not an entry's cost)
    warm = burst(base, 8 * args.workers * max(1, len(logs)), 2.0, f"warm-{name}")
    time.sleep(0.5)
    offsets = [log.stat().st_size if log.exists() else 0 for log in logs]
    got = burst(base, args.burst, args.burst_s, f"burst-{name}")
    time.sleep(1.0)  # gunicorn writes its access log after the response
    times = entry_times(logs, offsets)
    checks = database_checks(db_url, f"burst-{name}")
    ok = (got["codes"] == {302: args.burst} and warm["codes"] == {302: warm["entries"]} and not checks["without_slot"] and checks["participants"] == args.burst
          and checks["fill_spread"] <= 1 and times.get("p99_ms", 1e9) <= BURST_P99_MS)
    return {"backend": name, **got, "entry": times, **checks, "ok": ok}


def scaleout_phase(base: str, instances: list, db_url: str, args: argparse.Namespace, tmp: Path) -> dict:
    held0, _ = _held(db_url)
    run = run_participants(base, args, tmp, instances[0][0] if args.kill else None)
    held, dups = _held(db_url)
    checks = database_checks(db_url, "scale")
    acked = run.pop("acked")
    out = {**run, **checks, "acked": len(acked), "lost": len(acked - held), "duplicated": len(dups),
           "new_rows": len(held - held0), "answers_expected": args.participants * 30}
    out["ok"] = (out["lost"] == 0 and out["duplicated"] == 0 and out["workers_twice"] == 0 and not out["without_slot"]
                 and out["fill_spread"] <= 1 and out["completed"] == args.participants
                 and (not args.kill or out["killed_at_s"] is not None))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--burst", type=int, default=300, help="entries of the burst")
    parser.add_argument("--burst-s", type=float, default=30.0, help="seconds the burst is spread over")
    parser.add_argument("--participants", type=int, default=300)
    parser.add_argument("--pace", type=float, default=1.0)
    parser.add_argument("--arrival-s", type=float, default=30.0, help="participants arrive over this (real pace)")
    parser.add_argument("--instances", type=int, default=3)
    parser.add_argument("--kill", action=argparse.BooleanOptionalAction, default=True,
                        help="SIGKILL the first instance mid-run")
    parser.add_argument("--kill-at-s", type=float, default=None, help="default: a third into the run")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--threads", type=int, default=4)
    parser.add_argument("--duration-s", type=float, default=4.0)
    parser.add_argument("--run-time-s", type=float, default=900)
    parser.add_argument("--sqlite-burst", action=argparse.BooleanOptionalAction, default=True)
    parser.add_argument("--ffmpeg", default=shutil.which("ffmpeg"))
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    if args.kill_at_s is None:  # a third of a participant's session at this pace, after the arrivals begin
        args.kill_at_s = (10 * (args.duration_s + 4.5) + 15) / args.pace / 3
    factory, pg, nginx = (bench_server._load(m) for m in ("study_package_factory", "pg_cluster", "nginx_support"))
    for ok, why in (pg.can_start(), nginx.can_start()):
        if not ok:
            raise SystemExit(why)
    os.environ["B2F_STUDY_SECRET"] = bench_load.SECRET
    summary: dict = {"args": {k: str(v) for k, v in vars(args).items()}, "bursts": []}
    with tempfile.TemporaryDirectory(prefix="b2f-scale-") as tmpdir:
        tmp = Path(tmpdir)
        package = factory.write_package(tmp / "package", args.ffmpeg, duration_s=args.duration_s)
        if args.sqlite_burst:
            url = f"sqlite:///{tmp / 'burst.sqlite3'}"
            subprocess.run([sys.executable, "-m", "toolkit.cli", "study", "init-db", "--db", url],
                           check=True, capture_output=True, cwd=REPO)
            (one,) = start_instances(1, package, url, args, tmp / "sqlite")
            try:
                summary["bursts"].append(burst_phase("sqlite", one[1], [one[2]], url, args))
            finally:
                stop([one])
        with pg.throwaway_cluster() as admin:
            url = pg.create_database(admin, "scale")
            subprocess.run([sys.executable, "-m", "toolkit.cli", "study", "init-db", "--db", url],
                           check=True, capture_output=True, cwd=REPO)
            instances = start_instances(args.instances, package, url, args, tmp)
            try:
                ups = [b.removeprefix("http://") for _p, b, _l in instances]
                with nginx.running_nginx(package, ups) as (base, _ngx, _prefix):
                    summary["bursts"].append(burst_phase("postgres", base, [log for _p, _b, log in instances], url, args))
                    summary["scaleout"] = scaleout_phase(base, instances, url, args, tmp)
            finally:
                stop(instances)
    _print(summary)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=2, default=str))
    return 0 if all(b["ok"] for b in summary["bursts"]) and summary["scaleout"]["ok"] else 1


def _print(summary: dict) -> None:
    for b in summary["bursts"]:
        e = b["entry"]
        print(f"burst {b['backend']}: {b['entries']} entries over {b['seconds']:g} s, codes {b['codes']}; "
              f"in the worker p50/p95/p99 {e.get('p50_ms', 0):.1f} / {e.get('p95_ms', 0):.1f} / "
              f"{e.get('p99_ms', 0):.1f} ms; fill {b['fill']} (spread {b['fill_spread']}) -> "
              f"{'ok' if b['ok'] else 'FAILED'}")
    s = summary["scaleout"]
    retries = s["stats"].get("retry (connection error)", {}).get("n", 0)
    print(f"scale-out: {s['participants']} participants, {s['completed']} completed, instance killed at "
          f"{s['killed_at_s']} s; {s['acked']} answers acknowledged, lost {s['lost']}, duplicated "
          f"{s['duplicated']}; workers with two participations {s['workers_twice']}; without a slot "
          f"{s['without_slot']}; fill {s['fill']} "
          f"(spread {s['fill_spread']}); client resends {retries}; {s['wall_s']:.0f} s -> "
          f"{'ok' if s['ok'] else 'FAILED'}")


if __name__ == "__main__":
    raise SystemExit(main())
