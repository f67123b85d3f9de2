"""Paced load benchmark of the HIT server with locust (``bench/locust_participant.py``).

200 participants of a study package with 4 s videos (10 trials x 3 questions) arrive over 10 s and
take part like people (think times from the video durations, divided by the pace: 1 = real pace).
gunicorn (4 workers x 4 threads) serves SQLite or PostgreSQL behind a real nginx, which serves the
package's media itself (``study.server.nginx_conf``); locust runs in its own process. A trial is
one request, its answers with its viewing events, and the pages carry the state, as the page does
(``B2F_FLOW=page`` of the locust scenario). Reported per run: p50/p95/p99 per endpoint (client and
worker side), answers/s, the server's CPU ms per answer (CPU time of the gunicorn workers, of the
PostgreSQL backends and of nginx over the run, divided by the answers stored), the load
generator's CPU, and 0 lost / 0 duplicated (every acknowledged answer is in the database exactly
once; every 5th answer request is resent). Anchors in the same run: the old path (one request per
answer and per event, the state fetched after each page, media from Flask, no nginx) at the first pace, and the framework's floor
(``bench/floor_app.py``: a minimal Flask app inserting one row per request into the same database
under the same gunicorn settings), whose CPU ms per request the cost per answer is divided by.
The projected cores of a 300-participant study at x1 / x10 / x100 pace follow from the measured
cost and rate. Then the pace is raised step by step until the answers' p99 passes 250 ms.
Loopback only; every run is bounded by --run-time.

    .venv/bin/python bench/bench_load.py --db both --paces 1 10 --saturation 2 3 4 6 8 12 16
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import bench_server  # the closed-loop benchmark's helpers: gunicorn, the test modules
import floor_app
from sqlalchemy import create_engine, func, select, text
from sqlalchemy.orm import Session

from study.server.models import Answer

REPO = Path(__file__).resolve().parents[1]
LOCUSTFILE = REPO / "bench" / "locust_participant.py"
FLOOR_LOCUSTFILE = REPO / "bench" / "locust_floor.py"
#: participants of the study the projection is for, and the paces it is given at
PROJECT_PARTICIPANTS, PROJECT_PACES = 300, (1, 10, 100)
SECRET = "bench-secret"
SATURATION_P99_MS = 250.0
ENDPOINTS = ("POST answers", "POST events", "GET media (range)", "GET state", "GET page", "GET entry",
             "POST device", "POST consent", "POST start", "POST complete", "retry (connection error)")
TICK = os.sysconf("SC_CLK_TCK")


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of one process (``/proc/PID/stat``; 0 once it has exited)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except FileNotFoundError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / TICK


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            out += [int(p) for p in (task / "children").read_text().split()]
        except FileNotFoundError:
            continue
    return out


def _tree_cpu_s(pid: int) -> float:
    """CPU seconds of ``pid``'s live children (gunicorn's workers, a postmaster's backends)."""
    return sum(_cpu_s(c) for c in _children(pid))


def _postmaster(port: int) -> int | None:
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                cmd = (proc / "cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            if cmd and cmd[0].endswith(b"postgres") and f"-p {port}".encode() in b" ".join(cmd):
                return int(proc.name)
    return None


def _answer_span_s(db_url: str, pids: set[str]) -> float:
    """Seconds between the first and the last answer of ``pids`` (the server's receipt times)."""
    if not pids:
        return float("nan")
    engine = create_engine(db_url)
    with Session(engine) as s:
        first, last = s.execute(select(func.min(Answer.answered_at), func.max(Answer.answered_at))
                                .where(Answer.participant_id.in_(pids))).one()
    engine.dispose()
    return (last - first).total_seconds() if first is not None else float("nan")


def _acked(acks: Path) -> set[tuple]:
    """``(participant, trial, question, response)`` of every answer the load generator saw acknowledged."""
    from itsdangerous import URLSafeSerializer  # the app's own token format (Flask's dependency)

    signer = URLSafeSerializer(SECRET, salt="b2f-participant")
    acked = set()
    if acks.is_file():
        for line in acks.read_text().splitlines():
            token, trial, question, response = json.loads(line)
            acked.add((signer.loads(token), trial, question, response))
    return acked


def _stats(prefix: Path) -> dict[str, dict]:
    out = {}
    with open(f"{prefix}_stats.csv", newline="") as fh:
        for row in csv.DictReader(fh):
            if row["Name"] == "Aggregated":
                continue
            out[row["Name"]] = {"n": int(row["Request Count"]), "failures": int(row["Failure Count"]),
                                "p50_ms": float(row["50%"]), "p95_ms": float(row["95%"]),
                                "p99_ms": float(row["99%"]), "max_ms": float(row["Max Response Time"])}
    return out


def _endpoint(method: str, path: str) -> str:
    """The locust name of a request (``ENDPOINTS``) from its method and path."""
    if path.startswith("/media/"):
        return "GET media (range)"
    if path.startswith("/api/s/"):
        return f"{method} {path.rsplit('/', 1)[1]}"
    if path.startswith("/s/"):
        return "GET page"
    return "GET entry" if path == "/" else f"{method} other"


def request_times(log: Path, offset: int = 0) -> dict[str, list[float]]:
    """The worker's own ms per request (parse to response written), by endpoint, from a gunicorn
    access log (``bench_server.ACCESS_FORMAT``) from byte ``offset`` on."""
    times: dict[str, list[float]] = {}
    with open(log, "rb") as fh:
        fh.seek(offset)
        for line in fh.read().decode("utf-8", "replace").splitlines():
            parts = line.split()
            if len(parts) == 4 and parts[3].isdigit():
                times.setdefault(_endpoint(parts[0], parts[1]), []).append(int(parts[3]) / 1000.0)
    return times


def percentiles(ms: list[float]) -> dict[str, float]:
    """``n``, p50/p95/p99 and max of ``ms``."""
    ms = sorted(ms)
    return {"n": len(ms), **{f"p{round(100 * p)}_ms": ms[min(len(ms) - 1, int(p * len(ms)))]
                             for p in (0.50, 0.95, 0.99)}, "max_ms": ms[-1]}


def _server_times(log: Path, offset: int) -> dict[str, dict]:
    """p50/p95/p99 per endpoint of the access log from byte ``offset`` on, without the load
    generator's scheduling."""
    return {name: percentiles(ms) for name, ms in request_times(log, offset).items()}


def run_pace(name: str, db_url: str, base: str, gunicorn_pid: int, pg_port: int | None, pace: float,
             args: argparse.Namespace, tmp: Path, access_log: Path | None = None, *,
             nginx_pid: int | None = None, flow: str = "page") -> dict:
    """One locust run of ``args.participants`` at ``pace``; every figure of that run."""
    acks, prefix = tmp / f"acks-{name}-{flow}-{pace:g}.jsonl", tmp / f"locust-{name}-{flow}-{pace:g}"
    acks.unlink(missing_ok=True)
    held0, n0, _ = bench_server.held_answers(db_url)  # the database is shared by the runs: count this run's rows
    pm = _postmaster(pg_port) if pg_port else None
    cpu0, pg0 = _tree_cpu_s(gunicorn_pid), (_tree_cpu_s(pm) if pm else 0.0)
    ngx0 = _tree_cpu_s(nginx_pid) if nginx_pid else 0.0
    load0 = os.getloadavg()
    log_offset = access_log.stat().st_size if access_log and access_log.exists() else 0
    env = dict(os.environ, B2F_PACE=str(pace), B2F_USERS=str(args.participants), B2F_ACK_FILE=str(acks),
               B2F_RESEND_EVERY=str(args.resend_every), B2F_FLOW=flow)
    exe = shutil.which("locust", path=str(Path(sys.executable).parent)) or "locust"
    spawn = args.participants / args.arrival_s * pace
    cmd = [exe, "-f", str(LOCUSTFILE), "--headless", "-u", str(args.participants), "-r", f"{spawn:g}",
           "-H", base, "--csv", str(prefix), "--only-summary", "--loglevel", "WARNING",
           "--run-time", f"{int(args.run_time_s)}s", "--stop-timeout", "30", "--exit-code-on-error", "0"]
    t0 = time.perf_counter()
    log = prefix.with_suffix(".log")
    with open(log, "w") as err:  # a file, not a pipe: nothing can block the load generator
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=err)
        _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - t0
    cpu1, pg1 = _tree_cpu_s(gunicorn_pid), (_tree_cpu_s(pm) if pm else 0.0)
    ngx1 = _tree_cpu_s(nginx_pid) if nginx_pid else 0.0
    load1 = os.getloadavg()
    held, n1, dups = bench_server.held_answers(db_url)
    acked = _acked(acks)
    new = held - held0
    span = _answer_span_s(db_url, {a[0] for a in acked})
    stats = _stats(prefix)
    answers = n1 - n0
    server = _server_times(access_log, log_offset) if access_log and access_log.exists() else {}
    app_requests = sum(v["n"] for v in server.values())
    return {"backend": name, "pace": pace, "flow": flow, "media": "nginx" if nginx_pid else "flask",
            "participants": args.participants, "wall_s": wall,
            "app_requests": app_requests, "app_requests_per_s": app_requests / wall,
            "stats": stats, "server_stats": server, "answers": answers, "answers_per_s": answers / span if span else float("nan"),
            "server_cpu_ms_per_answer": 1000 * (cpu1 - cpu0) / answers if answers else float("nan"),
            "postgres_cpu_ms_per_answer": 1000 * (pg1 - pg0) / answers if (answers and pm) else None,
            "nginx_cpu_ms_per_answer": 1000 * (ngx1 - ngx0) / answers if (answers and nginx_pid) else None,
            "locust_cpu_s": usage.ru_utime + usage.ru_stime,
            "acked": len(acked), "lost": len(acked - held), "duplicated": len(dups),
            "unacked_rows": len(new - acked), "failures": sum(v["failures"] for v in stats.values()),
            "load_before": load0, "load_after": load1, "locust_exit": proc.returncode,
            "locust_stderr": log.read_text()[-500:]}


def run_floor(name: str, db_url: str, args: argparse.Namespace, tmp: Path, rate: float | None = None) -> dict:
    """The framework's floor: CPU ms per request of ``bench/floor_app.py`` under the same gunicorn
    settings on the same database (one row inserted per request). ``rate``: requests per second to
    send (a run's own request rate: per-request costs grow as the rate falls); ``None``: as fast as
    40 users with 50 ms pauses go."""
    floor_app.create_table(db_url)
    proc, base = bench_server._gunicorn(tmp / "package", db_url, args.workers, args.threads, tmp / f"floor-{name}",
                                        access_log=tmp / f"access-floor-{name}.log",  # as the app's: same cost
                                        keep_alive_s=args.keep_alive,
                                        app_spec="floor_app:create_app()", probe="/floor",
                                        extra_env={"PYTHONPATH": str(REPO / "bench")})
    try:
        engine = create_engine(db_url)
        with engine.connect() as conn:
            n0 = conn.execute(text("SELECT count(*) FROM floor_rows")).scalar()
        users = 40
        wait = users / rate if rate else 0.05
        per_user = (max(2, min(args.floor_requests, int(rate * args.floor_at_rate_s)) // users) if rate
                    else max(20, args.floor_requests // users))
        env = dict(os.environ, B2F_USERS=str(users), B2F_FLOOR_REQUESTS=str(per_user), B2F_FLOOR_WAIT_S=f"{wait:g}")
        exe = shutil.which("locust", path=str(Path(sys.executable).parent)) or "locust"
        cpu0 = _tree_cpu_s(proc.pid)
        subprocess.run([exe, "-f", str(FLOOR_LOCUSTFILE), "--headless", "-u", str(users), "-r", str(users),
                        "-H", base, "--only-summary", "--loglevel", "WARNING", "--run-time", "300s",
                        "--exit-code-on-error", "0"], env=env, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL, timeout=400)
        cpu1 = _tree_cpu_s(proc.pid)
        with engine.connect() as conn:
            n1 = conn.execute(text("SELECT count(*) FROM floor_rows")).scalar()
        engine.dispose()
    finally:
        proc.terminate()
        proc.wait(30)
    if n1 - n0 < users:
        raise RuntimeError(f"the floor app stored {n1 - n0} rows; see {tmp / f'floor-{name}'}")
    return {"backend": name, "requests": n1 - n0, "cpu_ms_per_request": 1000 * (cpu1 - cpu0) / (n1 - n0),
            "rate": rate}


def run_backend(name: str, db_url: str, package: Path, args: argparse.Namespace, tmp: Path,
                pg_port: int | None = None) -> tuple[list[dict], dict | None]:
    """Every pace of one database behind nginx, the old path's anchor and the floor."""
    nginx = bench_server._load("nginx_support")
    subprocess.run([sys.executable, "-m", "toolkit.cli", "study", "init-db", "--db", db_url], check=True,
                   capture_output=True, cwd=REPO)
    os.environ["B2F_STUDY_SECRET"] = SECRET
    access_log = tmp / f"access-{name}.log"
    proc, app_base = bench_server._gunicorn(package, db_url, args.workers, args.threads, tmp / f"instance-{name}",
                                            access_log=access_log, extra_env={"B2F_PROXY_FIX": "1"},
                                            keep_alive_s=args.keep_alive)
    results = []
    try:
        with nginx.running_nginx(package, [app_base.removeprefix("http://")]) as (base, ngx, _prefix):
            def one(pace: float, flow: str = "page", direct: bool = False, label: str = name) -> dict:
                return run_pace(label, db_url, app_base if direct else base, proc.pid, pg_port, pace, args, tmp,
                                access_log, nginx_pid=None if direct else ngx.pid, flow=flow)

            if args.warmup:  # every worker loads its templates and connections before the figures
                warm = argparse.Namespace(**{**vars(args), "participants": args.warmup})
                run_pace(f"{name}-warmup", db_url, base, proc.pid, pg_port, 50.0, warm, tmp, access_log,
                         nginx_pid=ngx.pid)
            if args.old_anchor and args.paces:
                results.append({**one(args.paces[0], flow="old", direct=True), "anchor": "old path"})
                print(_line(results[-1]), flush=True)
            for pace in args.paces:
                results.append(one(pace))
                print(_line(results[-1]), flush=True)
            for pace in args.saturation:
                results.append({**one(pace), "saturation_step": True})
                print(_line(results[-1]), flush=True)
                if results[-1]["stats"].get("POST answers", {}).get("p99_ms", 0) > SATURATION_P99_MS:
                    break
    finally:
        proc.terminate()
        proc.wait(30)
    floor = run_floor(name, db_url, args, tmp) if args.floor else None
    if args.floor and args.floor_at_rate_s:  # and at each reported run's own request rate
        for r in results:
            if not r.get("saturation_step") and r["app_requests"]:
                r["floor_at_rate"] = run_floor(name, db_url, args, tmp, rate=r["app_requests_per_s"])
    return results, floor


def cost_ms(r: dict) -> float:
    """All server-side CPU ms per answer of a run: app workers, PostgreSQL's backends, nginx."""
    return r["server_cpu_ms_per_answer"] + (r["postgres_cpu_ms_per_answer"] or 0) + (r["nginx_cpu_ms_per_answer"] or 0)


def peak_answers_per_s(participants: int, pace: float, trials: int = 10, questions: int = 3,
                       duration_s: float = 4.0) -> float:
    """The answers/s of ``participants`` all in their trials at once, at ``pace``: each answers
    ``questions`` per trial, one trial per video duration plus 1.5 s per question (the scenario)."""
    trial_s = duration_s + 1.5 * questions
    return participants * questions / trial_s * pace


def projection(results: list[dict], duration_s: float) -> list[dict]:
    """Cores a 300-participant study needs at x1 / x10 / x100 pace, per backend: its peak answer
    rate (every participant in the trials at once, :func:`peak_answers_per_s`) times the measured
    cost per answer (app workers + PostgreSQL + nginx) of the run closest to that rate."""
    out = []
    for backend in sorted({r["backend"] for r in results}):
        runs = [r for r in results if r["backend"] == backend and not r.get("anchor") and r["answers"]]
        if not runs:
            continue
        for pace in PROJECT_PACES:
            rate = peak_answers_per_s(PROJECT_PARTICIPANTS, pace, duration_s=duration_s)
            run = min(runs, key=lambda r: abs(r["answers_per_s"] - rate))
            out.append({"backend": backend, "pace": pace, "participants": PROJECT_PARTICIPANTS,
                        "answers_per_s": rate, "cpu_ms_per_answer": cost_ms(run), "cost_from_pace": run["pace"],
                        "cores": rate * cost_ms(run) / 1000})
    return out


def saturation(results: list[dict]) -> dict | None:
    """The last saturation step (or pace) whose answers p99 stayed <= 250 ms, and the first above."""
    steps = sorted((r for r in results), key=lambda r: r["pace"])
    under = [r for r in steps if r["stats"].get("POST answers", {}).get("p99_ms", 1e9) <= SATURATION_P99_MS]
    over = [r for r in steps if r["stats"].get("POST answers", {}).get("p99_ms", 0) > SATURATION_P99_MS]
    if not under:
        return None
    return {"backend": steps[0]["backend"], "pace": under[-1]["pace"], "answers_per_s": under[-1]["answers_per_s"],
            "p99_ms": under[-1]["stats"]["POST answers"]["p99_ms"],
            "next_pace": over[0]["pace"] if over else None,
            "next_answers_per_s": over[0]["answers_per_s"] if over else None,
            "next_p99_ms": over[0]["stats"]["POST answers"]["p99_ms"] if over else None}


def _line(r: dict) -> str:
    a, e = r["stats"].get("POST answers", {}), r["stats"].get("POST events", {})
    return (f"{r['backend']:>8} x{r['pace']:<4g} {r.get('anchor') or 'new':<8} answers p50/p95/p99 {a.get('p50_ms')}/{a.get('p95_ms')}/"
            f"{a.get('p99_ms')} ms, events {e.get('p50_ms')}/{e.get('p95_ms')}/{e.get('p99_ms')} ms, "
            f"{r['answers_per_s']:.0f} answers/s, CPU {r['server_cpu_ms_per_answer']:.2f} ms/answer"
            + (f" (+ PostgreSQL {r['postgres_cpu_ms_per_answer']:.2f})" if r["postgres_cpu_ms_per_answer"] else "")
            + (f" (+ nginx {r['nginx_cpu_ms_per_answer']:.2f})" if r["nginx_cpu_ms_per_answer"] is not None else "")
            + f", lost {r['lost']}, duplicated {r['duplicated']}, failures {r['failures']}, "
            f"load {r['load_before'][0]:.2f}->{r['load_after'][0]:.2f}")


def _print_run(r: dict) -> None:
    print(f"\n{r['backend']} x{r['pace']:g} ({r.get('anchor') or 'one request per trial, media by nginx'}): "
          f"{r['answers']} answers, lost {r['lost']}, duplicated {r['duplicated']}, failures {r['failures']}, "
          f"load {r['load_before'][0]:.2f}->{r['load_after'][0]:.2f}")
    print("  (client side: locust's response times; server side: the worker's own time per request)")
    for ep in ENDPOINTS:
        s, w = r["stats"].get(ep), r.get("server_stats", {}).get(ep)
        if s:
            line = f"  {ep:<20} n={s['n']:>6} p50 {s['p50_ms']:>6.0f}  p95 {s['p95_ms']:>6.0f}  p99 {s['p99_ms']:>6.0f} ms"
            if w:
                line += f"  | server p50 {w['p50_ms']:>6.1f}  p95 {w['p95_ms']:>6.1f}  p99 {w['p99_ms']:>6.1f} ms"
            print(line)


def _report(results: list[dict], floors: list[dict], args: argparse.Namespace) -> dict:
    """Print every run, the floor ratio, saturation and the projection; returns the JSON summary."""
    sat = [s for s in (saturation([r for r in results if r["backend"] == b and not r.get("anchor")])
                       for b in ("sqlite", "postgres")) if s]
    proj = projection(results, args.duration_s)
    print(f"\n{args.participants} participants arriving over {args.arrival_s:g} s / pace, gunicorn -w "
          f"{args.workers} --threads {args.threads}; load average {os.getloadavg()}")
    for r in results:
        _print_run(r)
    for f in floors:
        print(f"\nfloor ({f['backend']}): minimal Flask app, one INSERT per request: "
              f"{f['cpu_ms_per_request']:.2f} CPU ms per request ({f['requests']} requests)")
        for r in (r for r in results if r["backend"] == f["backend"]):
            r["floor_ratio"] = r["server_cpu_ms_per_answer"] / f["cpu_ms_per_request"]
            line = (f"  x{r['pace']:g} {r.get('anchor') or 'new'}: {r['server_cpu_ms_per_answer']:.2f} CPU ms per "
                    f"answer in the workers = {r['floor_ratio']:.2f} x the floor")
            matched = r.get("floor_at_rate")
            if matched:
                r["floor_ratio_at_rate"] = r["server_cpu_ms_per_answer"] / matched["cpu_ms_per_request"]
                line += (f"; the floor at this run's {r['app_requests_per_s']:.0f} requests/s: "
                         f"{matched['cpu_ms_per_request']:.2f} ms per request, {r['floor_ratio_at_rate']:.2f} x")
            print(line)
    for s in sat:
        print(f"saturation {s}")
    for q in proj:
        print(f"projection {q['backend']}: {q['participants']} participants at x{q['pace']}: "
              f"{q['answers_per_s']:.0f} answers/s (peak) x {q['cpu_ms_per_answer']:.2f} CPU ms (measured at "
              f"x{q['cost_from_pace']:g}) = {q['cores']:.2f} cores")
    return {"args": {k: str(v) for k, v in vars(args).items()}, "results": results, "floor": floors,
            "saturation": sat, "projection": proj}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", type=int, default=200)
    parser.add_argument("--arrival-s", type=float, default=10.0, help="participants arrive over this (real pace)")
    parser.add_argument("--paces", type=float, nargs="*", default=[1.0, 10.0], help="paces reported per endpoint")
    parser.add_argument("--saturation", type=float, nargs="*", default=[2, 3, 4, 6, 8, 12, 16],
                        help="paces tried in turn until the answers' p99 passes 250 ms")
    parser.add_argument("--workers", type=int, default=4)
    parser.add_argument("--threads", type=int, default=4)
    parser.add_argument("--db", choices=["sqlite", "postgres", "both"], default="both")
    parser.add_argument("--duration-s", type=float, default=4.0, help="video duration of the package")
    parser.add_argument("--resend-every", type=int, default=5)
    parser.add_argument("--warmup", type=int, default=20, help="participants of an unreported warm-up run")
    parser.add_argument("--run-time-s", type=float, default=400, help="limit of one locust run")
    parser.add_argument("--old-anchor", action=argparse.BooleanOptionalAction, default=True,
                        help="also run the old path (one request per answer, media from Flask) at the first pace")
    parser.add_argument("--floor", action=argparse.BooleanOptionalAction, default=True,
                        help="measure the framework's floor (bench/floor_app.py) on each database")
    parser.add_argument("--floor-requests", type=int, default=4000)
    parser.add_argument("--floor-at-rate-s", type=float, default=60,
                        help="seconds of the floor run at each reported run's own request rate")
    parser.add_argument("--keep-alive", type=int, default=75,
                        help="gunicorn --keep-alive seconds (behind nginx: longer than its idle upstream connections)")
    parser.add_argument("--ffmpeg", default=shutil.which("ffmpeg"), help="ffmpeg to build the package with")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    factory, pg = bench_server._load("study_package_factory"), bench_server._load("pg_cluster")
    if args.ffmpeg is None:
        raise SystemExit("ffmpeg is needed to build the benchmark package")
    results: list[dict] = []
    floors: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="b2f-load-") as tmpdir:
        tmp = Path(tmpdir)
        package = factory.write_package(tmp / "package", args.ffmpeg, duration_s=args.duration_s)
        if args.db in ("sqlite", "both"):
            runs, floor = run_backend("sqlite", f"sqlite:///{tmp / 'load.sqlite3'}", package, args, tmp)
            results, floors = results + runs, floors + ([floor] if floor else [])
        if args.db in ("postgres", "both"):
            ok, why = pg.can_start()
            if not ok:
                raise SystemExit(f"postgres: {why}")
            with pg.throwaway_cluster() as admin:
                url = pg.create_database(admin, "load")
                port = int(admin.rsplit(":", 1)[1].split("/", 1)[0])
                runs, floor = run_backend("postgres", url, package, args, tmp, pg_port=port)
                results, floors = results + runs, floors + ([floor] if floor else [])
    summary = _report(results, floors, args)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=2, default=str))
    bad = [r for r in results if r["lost"] or r["duplicated"]]
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
