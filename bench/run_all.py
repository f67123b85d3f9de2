"""Run the benchmarks and print one table with the machine described (``bench/run``).

Each benchmark script writes its figures to ``--json``; this collects them, puts each figure
next to its anchor and prints a Markdown table (also written to ``bench/results/table.md``).
Figures measured on a loaded machine are inflated; the load average is printed with them.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"


def machine() -> str:
    cpu = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import torch

    mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    return (f"{cpu}, {os.cpu_count()} cores, {mem:.0f} GiB; {platform.system()} {platform.release()}; "
            f"Python {platform.python_version()}, torch {torch.__version__} (CPU); no GPU")


def run(script: str, *args: str, timeout: float = 1800) -> dict:
    out = RESULTS / f"{Path(script).stem}.json"
    out.unlink(missing_ok=True)
    cmd = [sys.executable, str(ROOT / "bench" / script), *args, "--json", str(out)]
    print("$", " ".join(cmd[1:]), flush=True)
    subprocess.run(cmd, check=False, timeout=timeout, cwd=ROOT)
    return json.loads(out.read_text()) if out.is_file() else {}


def pick(rows: list[dict], **match) -> dict:
    for r in rows:
        if all(r.get(k) == v for k, v in match.items()):
            return r
    return {}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="fewer repeats and participants")
    p.add_argument("--no-demo", action="store_true", help="skip the end-to-end demo timing")
    p.add_argument("--no-server", action="store_true", help="skip the server load benchmark")
    a = p.parse_args(argv)
    RESULTS.mkdir(parents=True, exist_ok=True)
    load0 = os.getloadavg()[0]
    rows: list[tuple[str, str, str]] = []

    st = run("bench_streaming.py", "--threads", "2", "--frames", "1000" if a.quick else "5000",
             "--windows", "50", "90", "--variants", "fixed", "faithful", "--modes", "last", "causal", "onnx").get("results", [])
    for preset in ("paper", "tiny"):
        for variant in ("fixed", "faithful"):
            for w in (50, 90):
                base = pick(st, preset=preset, variant=variant, window=w, mode="last")
                if base:
                    rows.append((f"B2F streaming, {preset}/{variant}, window {w}: ms/frame median / p99 / p99.9 (RSS)",
                                 f"{base['median_ms']:.2f} / {base['p99_ms']:.2f} / {base['p999_ms']:.2f} ms "
                                 f"({base['rss_mb']:.0f} MB)",
                                 "paper: 10.3-13.3 ms/frame on an RTX 4090; target here <= 2 / 5 ms"))
                for mode, label in (("causal", "torch"), ("onnx", "ONNX Runtime")):
                    r = pick(st, preset=preset, variant=variant, window=w, mode=mode)
                    if r and base:
                        rows.append((f"  causal streaming (causal_window, cached, {label}), {preset}, window {w}: "
                                     "median / p99 / p99.9 (RSS)",
                                     f"{r['median_ms']:.2f} / {r['p99_ms']:.2f} / {r['p999_ms']:.2f} ms "
                                     f"({r['rss_mb']:.0f} MB), {r['ratio_to_last']:.1f}x faster",
                                     f"same run, row above: {base['median_ms']:.2f} ms median; target <= 2 / 5 ms"))
    gen = run("bench_generate.py", "--threads", "2", "--frames", "5000").get("results", [])
    for r in gen:
        rows.append((f"offline generation, {r['preset']}/{r['variant']}, 5,000 frames",
                     f"{r['frames_per_s']:.0f} frames/s", "real time = 30 frames/s"))
    rd = run("bench_render.py", "--seconds", "10", "--repeats", "1" if a.quick else "3", "--workers", "2")
    if rd:
        rows.append(("render, 10 s side-by-side pair (2 x 512x512 + insets): render only",
                     f"{rd['render_fps']:.1f} composed frames/s", "target >= 30 (real time), floor 10"))
        rows.append(("  encode only (libx264 yuv420p)", f"{rd['encode_fps']:.1f} frames/s", "real time = 30"))
        rows.append(("  render_pair, overlapped", f"{rd['pipelined_s_per_stimulus']:.1f} s per stimulus "
                     f"({rd['pipelined_fps']:.1f} frames/s)", "10 s of video"))
        if rd.get("pool_fps"):
            rows.append(("  render_many, 2 processes", f"{rd['pool_s_per_stimulus']:.1f} s per stimulus "
                         f"({rd['pool_fps']:.1f} frames/s)", "10 s of video"))
    if not a.no_server:
        sv = run("bench_server.py", "--participants", "50" if a.quick else "200", "--db", "both").get("results", [])
        for r in sv:
            rows.append((f"HIT server, {r['participants']} participants at once, closed loop (old anchor), gunicorn, {r['backend']}",
                         f"{r['answers_per_s']:.0f} answers/s, p50 {r['p50_ms']:.0f} ms, p99 {r['p99_ms']:.0f} ms, "
                         f"lost {r['lost']}, duplicated {r['duplicated']}",
                         "zero lost / duplicated"))
        ld = run("bench_load.py", "--participants", "50" if a.quick else "200", "--db", "both",
                 *(["--saturation"] if a.quick else []), timeout=3600)
        for r in ld.get("results", []):
            if r.get("saturation_step"):
                continue
            load = f"load {r['load_before'][0]:.1f}->{r['load_after'][0]:.1f}"
            for ep in ("POST answers", "POST events", "GET media (range)", "GET state"):
                s, w = r["stats"].get(ep), r.get("server_stats", {}).get(ep)
                if s:
                    server = (f"; in the worker {w['p50_ms']:.1f} / {w['p95_ms']:.1f} / {w['p99_ms']:.1f} ms"
                              if w else "")
                    rows.append((f"HIT server, locust, {r['participants']} participants at x{r['pace']:g} pace, "
                                 f"{r['backend']}: {ep} p50 / p95 / p99",
                                 f"{s['p50_ms']:.0f} / {s['p95_ms']:.0f} / {s['p99_ms']:.0f} ms{server} ({load})",
                                 "answers, events p99 <= 25 ms (x1), <= 150 ms (x10)" if ep.startswith("POST") else ""))
            pg = f" + PostgreSQL {r['postgres_cpu_ms_per_answer']:.2f}" if r.get("postgres_cpu_ms_per_answer") else ""
            ngx = f" + nginx {r['nginx_cpu_ms_per_answer']:.2f}" if r.get("nginx_cpu_ms_per_answer") is not None else ""
            ratio = f", {r['floor_ratio']:.2f} x the floor" if r.get("floor_ratio") else ""
            if r.get("floor_ratio_at_rate"):
                ratio += f" ({r['floor_ratio_at_rate']:.2f} x at the run's {r['app_requests_per_s']:.0f} requests/s)"
            rows.append((f"  x{r['pace']:g}, {r['backend']} ({r.get('anchor') or 'a trial per request, media by nginx'}): "
                         "worker CPU per answer, lost / duplicated",
                         f"{r['server_cpu_ms_per_answer']:.2f} ms{pg}{ngx}{ratio}, {r['answers_per_s']:.0f} answers/s, "
                         f"lost {r['lost']}, duplicated {r['duplicated']}", "<= 3 ms in the worker, <= 2 x the floor"))
        for f in ld.get("floor", []):
            rows.append((f"  floor, {f['backend']}: minimal Flask app, one INSERT per request, same gunicorn",
                         f"{f['cpu_ms_per_request']:.2f} CPU ms per request", "the anchor of the cost"))
        for q in ld.get("projection", []):
            rows.append((f"  projection, {q['backend']}: {q['participants']} participants at x{q['pace']:g}",
                         f"{q['answers_per_s']:.0f} answers/s peak x {q['cpu_ms_per_answer']:.2f} ms = "
                         f"{q['cores']:.1f} cores", "from the measured cost"))
        sc = run("bench_scaleout.py", *(["--burst", "60", "--burst-s", "6", "--participants", "30", "--pace", "10"]
                                        if a.quick else []), timeout=3600)
        for b in sc.get("bursts", []):
            e = b["entry"]
            rows.append((f"HIT server, burst of {b['entries']} entries in {b['seconds']:g} s, {b['backend']}: "
                         "entry in the worker p50 / p95 / p99, fill spread",
                         f"{e.get('p50_ms', 0):.1f} / {e.get('p95_ms', 0):.1f} / {e.get('p99_ms', 0):.1f} ms, "
                         f"spread {b['fill_spread']}", "p99 <= 100 ms, spread <= 1"))
        if sc.get("scaleout"):
            x = sc["scaleout"]
            rows.append((f"HIT server, 3 instances behind nginx on PostgreSQL, one SIGKILLed, "
                         f"{x['participants']} participants",
                         f"{x['completed']} completed, lost {x['lost']}, duplicated {x['duplicated']}, "
                         f"workers twice {x['workers_twice']}, spread {x['fill_spread']}",
                         "all complete, 0 lost / duplicated / twice, spread <= 1"))
        for s in ld.get("saturation", []):
            nxt = (f"; x{s['next_pace']:g}: {s['next_answers_per_s']:.0f} answers/s, p99 {s['next_p99_ms']:.0f} ms"
                   if s.get("next_pace") else "")
            rows.append((f"HIT server, locust saturation, {s['backend']}",
                         f"{s['answers_per_s']:.0f} answers/s at x{s['pace']:g} (answers p99 {s['p99_ms']:.0f} ms){nxt}",
                         "answers/s while answers p99 <= 250 ms"))
    if not a.no_demo:
        import tempfile

        with tempfile.TemporaryDirectory(prefix="b2f-bench-demo-") as tmp:
            t0 = time.perf_counter()
            proc = subprocess.run([sys.executable, "-m", "toolkit.cli", "demo", "--out", tmp], cwd=ROOT,
                                  capture_output=True, text=True, timeout=3600)
            wall = time.perf_counter() - t0
        rows.append(("`b2f demo` end to end (fresh folder)", f"{wall / 60:.1f} min"
                     + ("" if proc.returncode == 0 else f" (FAILED, exit {proc.returncode})"), "<= 10 min on 2 cores"))

    head = (f"Measured {date.today().isoformat()} on {machine()}. Load average {load0:.1f} at the start, "
            f"{os.getloadavg()[0]:.1f} at the end.\n")
    table = ["| figure | measured | anchor |", "|---|---|---|"] + [f"| {a_} | {b} | {c} |" for a_, b, c in rows]
    text = head + "\n" + "\n".join(table) + "\n"
    (RESULTS / "table.md").write_text(text)
    print("\n" + text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
