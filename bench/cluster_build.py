"""Benchmark: a study's renders on the local process pool vs a Dask ``LocalCluster`` (issue 38).

One run on this machine renders the same study (``--main`` clips of ``--clip-s`` seconds at the
default 512 px, static baseline, catch trials and the practice: ``2 * main + 3`` videos, B2F faces
generated once and copied) four times, each into a fresh package through ``build_study``:

* ``pool-1`` / ``pool-2``: the local process pool (``--workers 1`` / ``2``, today's engine);
* ``dask-1`` / ``dask-2``: a loopback ``LocalCluster`` of 1 / 2 worker processes (1 thread
  each), through ``--scheduler``.

For each: videos/min over the whole render stage (engine start-up included) and in steady state
(from the ``w``-th to the last arrival, ``w`` workers), the workers' own seconds per video and
their CPU seconds per video (``RenderedVideo.cpu_s``: the worker's threads and its ffmpeg during
the job; and the ended worker processes' whole CPU, start-up included; the machine's other jobs
inflate these little), the
client's seconds per video (submit + receive + write, ``RenderReport.client_s``) and its share of
a video's render time, and the bytes shipped per job (the pickled ``RenderJob`` out, video and
poster back). Then a model of a 7,000-video build of 10 s pairs on N = 1, 4, 16, 64 worker
processes: each worker renders at dask-2's steady per-worker rate scaled from ``--clip-s`` to 10 s
by frames (or at dask-2's CPU seconds per video: one worker process per idle core), the client
handles one result at a time (its measured seconds per video, scaled the same way), the client's
link moves the bytes at ``--link-mbit``: a build takes ``7000 * max(r / N, c, bytes / link)``.

``--pin`` runs an engine of ``w`` workers on ``w`` cores only (the process's CPU affinity, which the
workers and their ffmpeg inherit): one core per worker, as on a cluster of one-core workers. Without
it a single worker spreads over every core (its ffmpeg and, with a core to spare, llvmpipe's
threads), which bounds the 2 vs 1 worker speed-up on 2 cores (printed).

Pause other jobs first, and run it from a clean checkout when others edit ``render/`` (every pool
or worker process imports the code as it is on disk when it starts). The spawn start method
re-runs this file's top level: it is guarded.

    .venv/bin/python bench/cluster_build.py [--main 2] [--clip-s 2] [--pin] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import resource
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

TOML = """
[study]
id = "bench-cluster"
title = "Cluster bench"
[model]
checkpoint = "default"
converter = "default"
[clips]
paths = [{paths}]
main = {main}
duration_s = {clip_s}
[style]
clip = "{style}"
[[experiments]]
preset = "static"
[catch]
clips = 1
[presentation]
main_trials = {main}
catch_trials = 1
"""

VIDEOS = 7000
WORKERS_N = (1, 4, 16, 64)
FULL_S = 10.0


class Recording:
    """An engine that remembers the jobs submitted to it (their pickled size is measured after
    the timed run)."""

    def __init__(self, engine: Any) -> None:
        self.engine = engine
        self.jobs: list[Any] = []

    def __enter__(self) -> Recording:
        self.engine.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self.engine.__exit__(*exc)

    def submit(self, job: Any) -> Any:
        self.jobs.append(job)
        return self.engine.submit(job)

    def completed(self, futures: list[Any]) -> Any:
        return self.engine.completed(futures)

    def result(self, future: Any) -> Any:
        return self.engine.result(future)

    def workers(self) -> int:
        return self.engine.workers()


def _children_cpu_s() -> float:
    """CPU seconds of this process's ended children (pool or worker processes, their ffmpeg)."""
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _row(name: str, workers: int, result: Any, jobs: list[Any], cpu_s: float) -> dict[str, Any]:
    rep = result.render
    n = len(rep.arrivals)
    steady_n = n - workers
    steady_s = rep.arrived_s[-1] - rep.arrived_s[workers - 1]
    sent = statistics.mean(len(pickle.dumps(j, protocol=5)) for j in jobs)
    work = rep.work_s / n
    return {"engine": name, "workers": workers, "videos": n, "render_stage_s": rep.wall_s, "start_s": rep.start_s,
            "process_cpu_s_per_video": cpu_s / n, "worker_cpu_s_per_video": rep.cpu_s / n,
            "videos_per_min": 60 * n / rep.wall_s,
            "steady_videos_per_min": 60 * steady_n / steady_s if steady_n > 0 and steady_s > 0 else None,
            "worker_s_per_video": work, "client_s_per_video": rep.client_s / n,
            "client_share_of_render": rep.client_s / n / work, "sent_bytes_per_job": sent,
            "received_bytes_per_job": rep.received_bytes / n, "frames": result.manifest.stimuli[0].frames,
            "load_average": os.getloadavg()[0]}


def _projection(dask2: dict[str, Any], link_mbit: float) -> list[dict[str, Any]]:
    """7,000 videos of 10 s on N workers, two ways: each worker at dask-2's measured steady rate
    (this run's load), and one worker per idle core (its CPU seconds per video)."""
    scale = FULL_S * 30 / dask2["frames"]  # 10 s at 30 fps, by frames
    r_load = 60 / (dask2["steady_videos_per_min"] / dask2["workers"]) * scale  # s per video per worker
    r_core = dask2["worker_cpu_s_per_video"] * scale
    c = dask2["client_s_per_video"] * scale
    b = (dask2["sent_bytes_per_job"] + dask2["received_bytes_per_job"]) * scale
    link_s = b * 8 / (link_mbit * 1e6)
    rows = []
    for n in WORKERS_N:
        row: dict[str, Any] = {"workers": n, "client_s": c, "link_s": link_s}
        for tag, r in (("load", r_load), ("core", r_core)):
            per = max(r / n, c, link_s)
            row[f"hours_{tag}"] = VIDEOS * per / 3600
            row[f"bound_{tag}"] = "workers" if per == r / n else ("client" if per == c else "link")
            row[f"s_per_video_{tag}"] = r
        rows.append(row)
    return rows


def _means(rows: list[dict[str, Any]], key: str) -> dict[str, float]:
    """``key``'s mean over each engine's runs (runs without it left out)."""
    values: dict[str, list[float]] = {}
    for r in rows:
        if r[key]:
            values.setdefault(r["engine"], []).append(r[key])
    return {k: statistics.mean(v) for k, v in values.items()}


def _print(rows: list[dict[str, Any]], proj: list[dict[str, Any]], cpus: int) -> None:
    print("| engine | cores | videos | render stage (start) | videos/min (all) | videos/min (steady) | worker s/video "
          "| worker CPU s/video (job / process) | client s/video (share of a render) | bytes out / back per job |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        steady = "-" if r["steady_videos_per_min"] is None else f"{r['steady_videos_per_min']:.1f}"
        print(f"| {r['engine']} | {r.get('cores', '-')} | {r['videos']} | {r['render_stage_s']:.1f} s ({r['start_s']:.1f} s) | "
              f"{r['videos_per_min']:.1f} | {steady} | {r['worker_s_per_video']:.2f} | "
              f"{r['worker_cpu_s_per_video']:.2f} / {r['process_cpu_s_per_video']:.1f} | "
              f"{r['client_s_per_video'] * 1e3:.0f} ms "
              f"({100 * r['client_share_of_render']:.1f} %) | {r['sent_bytes_per_job'] / 1e3:.0f} kB / "
              f"{r['received_bytes_per_job'] / 1e3:.0f} kB |")
    steady, whole = _means(rows, "steady_videos_per_min"), _means(rows, "videos_per_min")
    for a, b in (("dask-2", "dask-1"), ("pool-2", "pool-1"), ("dask-1", "pool-1"), ("dask-2", "pool-2")):
        if a in steady and b in steady:
            print(f"{a} / {b}: {steady[a] / steady[b]:.2f}x steady, {whole[a] / whole[b]:.2f}x whole stage"
                  " (means over repeats)")
    for name in ("dask-1", "pool-1"):
        one = [r for r in rows if r["engine"] == name]
        if one:
            used = statistics.mean(r["worker_cpu_s_per_video"] / r["worker_s_per_video"] for r in one)
            print(f"{name}: one job keeps {used:.2f} cores busy (its CPU / wall seconds: the renderer and its "
                  f"ffmpeg overlap), so {cpus} cores allow at most "
                  f"{min(cpus, 2) / max(used, 1.0):.2f}x with 2 workers")
    print(f"\n{VIDEOS} videos of {FULL_S:.0f} s:")
    print("| worker processes | at this run's load | one worker per idle core |")
    print("|---|---|---|")
    for p in proj:
        print(f"| {p['workers']} | {p['hours_load']:.1f} h ({p['bound_load']}) | "
              f"{p['hours_core']:.1f} h ({p['bound_core']}) |")
    p = proj[0]
    print(f"(per worker {p['s_per_video_load']:.1f} s / {p['s_per_video_core']:.1f} s per video, client "
          f"{p['client_s'] * 1e3:.0f} ms, link {p['link_s'] * 1e3:.0f} ms per video)")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--main", type=int, default=2, help="main clips (videos: 2 * main + 3)")
    p.add_argument("--clip-s", type=float, default=2.0, help="seconds per clip")
    p.add_argument("--engines", default="pool-1,pool-2,dask-1,dask-2",
                   help="in this order (a name again: measured again; ratios from the means)")
    p.add_argument("--link-mbit", type=float, default=1000.0, help="the client's link in the projection")
    p.add_argument("--pin", action="store_true",
                   help="run an engine of N workers (its workers, their ffmpeg and the client) on N cores only "
                   "(the process's CPU affinity): one core per worker, as on a cluster of one-core workers")
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    all_cpus = sorted(os.sched_getaffinity(0))

    from render.gl import configure

    configure()
    import distributed

    from b2f.synth.world import generate_world
    from study.stimuli.builder import build_study
    from study.stimuli.dask_engine import DaskEngine
    from study.stimuli.render_pool import LocalPool

    tmp = Path(tempfile.mkdtemp(prefix="b2f-cluster-bench-"))
    try:
        generate_world(tmp / "world", args.main + 2, seed=11, duration_s=args.clip_s + 0.5, progress=False)
        clips = sorted((tmp / "world" / "motion_data" / "smplx_322" / "synthetic").glob("*.npy"))
        toml = tmp / "study.toml"
        toml.write_text(TOML.format(paths=", ".join(f'"{c}"' for c in clips[:-1]), main=args.main,
                                    clip_s=args.clip_s, style=clips[-1]))
        faces_from: Path | None = None
        rows = []
        for i, name in enumerate(args.engines.split(",")):
            kind, n = name.split("-")
            out = tmp / f"{i}-{name}"
            if faces_from is not None:
                shutil.copytree(faces_from / "faces", out / "faces")
            cores = all_cpus[:int(n)] if args.pin else all_cpus
            if len(cores) < int(n) and args.pin:
                p.error(f"--pin: {name} needs {n} cores, this process may use {len(all_cpus)}")
            os.sched_setaffinity(0, cores)  # inherited by the workers and their ffmpeg
            cluster, cpu0 = None, _children_cpu_s()
            if kind == "pool":
                engine = Recording(LocalPool(int(n)))
            else:
                cluster = distributed.LocalCluster(n_workers=int(n), threads_per_worker=1, processes=True,
                                                   host="127.0.0.1", dashboard_address=None,
                                                   worker_dashboard_address=None)
                engine = Recording(DaskEngine(cluster.scheduler_address))
            try:
                t0 = time.perf_counter()
                result = build_study(toml, out, progress=False, engine=engine)
                print(f"{name}: build {time.perf_counter() - t0:.1f} s", file=sys.stderr)
            finally:
                if cluster is not None:
                    cluster.close()
                os.sched_setaffinity(0, all_cpus)
            faces_from = faces_from or out
            rows.append({**_row(name, int(n), result, engine.jobs, _children_cpu_s() - cpu0), "cores": len(cores)})
        dask2 = [r for r in rows if r["engine"] == "dask-2" and r["steady_videos_per_min"]]
        proj = _projection(dask2[-1], args.link_mbit) if dask2 else []
        _print(rows, proj, len(all_cpus))
        print(f"load average at the end: {os.getloadavg()}")
        if args.json is not None:
            args.json.write_text(json.dumps({"rows": rows, "projection": proj}, indent=2))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
