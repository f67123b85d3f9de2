"""Speed of whole stimuli, before and after, in one run: composed A|B frames per second through
``render.stimulus.render_many`` (rendering and H.264 encoding, a process pool) on a real
character.

Each variant is a source tree whose ``render/`` (and ``b2f/``) a fresh interpreter imports via
``PYTHONPATH`` (e.g. ``git worktree add --detach /tmp/before <commit>``), so "before" is the
earlier renderer itself, not an imitation; the variants run in turns (before, after, before,
after, ...) so drifting load hits them alike. Every job is one pair of ``--seconds`` of
``render.motion.demo_body`` with a moving face on side A and the neutral face on side B
(aligned vs static), ``--size`` pixels per side, the default ``RenderConfig`` of that tree.

    .venv/bin/python bench/render_speed.py --variant before=/tmp/before --variant after=. \\
        --character ../shared/characters/rpm_visemes.glb [--workers 2] [--jobs 4] [--seconds 5]

Prints per run and per variant (median): composed frames/s (wall, after a warm-up pair on each
worker), CPU milliseconds per frame (the workers and their ffmpeg runs, from /proc), and the load
average beside them.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _proc_cpu_s(pid: int) -> float:
    """CPU seconds of process ``pid`` and of its children it has waited for (its ffmpeg runs)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return sum(int(v) for v in fields[11:15]) / os.sysconf("SC_CLK_TCK")  # utime stime cutime cstime


def run_jobs(character: Path | None, size: int, seconds: float, jobs: int, workers: int) -> dict:
    """Render ``jobs`` pairs on a pool of ``workers`` processes (this interpreter's ``render/``),
    timed after each worker has rendered a short warm-up pair (spawned, imported, loaded the
    character): the steady rate a study build's pool runs at. The workers start as that tree's
    ``render_many`` starts them (its ``init_worker`` with its own arguments)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from render.gl import configure

    configure()
    import numpy as np

    from render import stimulus
    from render.avatar.expressions import expression_weights
    from render.conditions import condition_side
    from render.config import RenderConfig
    from render.motion import demo_body
    from render.stimulus import PairJob

    kw = {"character": character} if character is not None else {}
    cfg = RenderConfig.for_size(size, size, **kw)
    t = int(round(seconds * cfg.fps))
    body = demo_body(t)
    phase = np.sin(np.arange(t) / 9.0)[:, None]
    face = (np.clip(phase, 0, 1) * expression_weights("happy")
            + np.clip(-phase, 0, 1) * expression_weights("surprised")).astype(np.float32)
    left, right = condition_side("aligned", body, face), condition_side("static", body)
    short = np.arange(12)
    warm_l, warm_r = condition_side("aligned", body.take(short), face[short]), condition_side("static", body.take(short))
    gl_threads = getattr(stimulus, "gl_threads_for", None)
    initargs = (gl_threads(workers),) if gl_threads else ()
    with tempfile.TemporaryDirectory() as tmp, ProcessPoolExecutor(
            max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
            initializer=stimulus.init_worker, initargs=initargs) as pool:
        warm = [PairJob(warm_l, warm_r, Path(tmp) / f"warm{k}.mp4", cfg) for k in range(2 * workers)]
        list(pool.map(stimulus._run_job, warm))
        pids = list(pool._processes)
        out = [PairJob(left, right, Path(tmp) / f"job{k}.mp4", cfg) for k in range(jobs)]
        c0 = sum(_proc_cpu_s(pid) for pid in pids)
        t0 = time.perf_counter()
        infos = list(pool.map(stimulus._run_job, out))
        wall = time.perf_counter() - t0
        cpu = sum(_proc_cpu_s(pid) for pid in pids) - c0
    frames = sum(i.frames for i in infos)
    return {"frames": frames, "wall_s": wall, "fps": frames / wall, "cpu_ms_per_frame": 1e3 * cpu / frames,
            "frame_size": list(cfg.frame_size), "inset": cfg.inset_size, "load": os.getloadavg()[0],
            "lp_num_threads": gl_threads(workers) if gl_threads else "default"}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--variant", action="append", default=[], metavar="NAME=TREE",
                   help="a source tree to time (repeatable; in this order)")
    p.add_argument("--character", type=Path, default=None)
    p.add_argument("--size", type=int, default=512)
    p.add_argument("--seconds", type=float, default=5.0, help="length of each stimulus")
    p.add_argument("--jobs", type=int, default=4, help="stimuli per run")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--repeats", type=int, default=2, help="turns of every variant")
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    character = args.character.resolve() if args.character else None
    if args.child:
        print(json.dumps(run_jobs(character, args.size, args.seconds, args.jobs, args.workers)))
        return 0
    if not args.variant:
        p.error("give at least one --variant NAME=TREE")
    variants = []
    for v in args.variant:
        name, sep, tree = v.partition("=")
        root = Path(tree).resolve()
        if not sep or not (root / "render" / "stimulus.py").is_file():
            p.error(f"--variant {v}: expected NAME=TREE with TREE/render/stimulus.py")
        variants.append((name, root))
    script = Path(__file__).resolve()
    results: dict[str, list[dict]] = {name: [] for name, _ in variants}
    for turn in range(args.repeats):
        for name, root in variants:
            env = {**os.environ, "PYTHONPATH": str(root)}
            cmd = [sys.executable, str(script), "--child", "--size", str(args.size), "--seconds", str(args.seconds),
                   "--jobs", str(args.jobs), "--workers", str(args.workers)]
            if character is not None:
                cmd += ["--character", str(character)]
            done = subprocess.run(cmd, env=env, cwd=root, capture_output=True, text=True)
            if done.returncode:
                sys.stderr.write(done.stderr[-3000:])
                raise SystemExit(f"variant {name} ({root}) failed with exit status {done.returncode}")
            r = json.loads(done.stdout.strip().splitlines()[-1])
            results[name].append(r)
            print(f"turn {turn + 1} {name:10s} {r['fps']:6.1f} frames/s  {r['cpu_ms_per_frame']:6.1f} ms CPU/frame  "
                  f"({r['frames']} frames of {r['frame_size'][0]}x{r['frame_size'][1]}, inset {r['inset']}, "
                  f"{r['wall_s']:.1f} s, load {r['load']:.1f})", flush=True)
    print(f"median of {args.repeats} ({args.jobs} stimuli of {args.seconds:g} s, {args.workers} workers, "
          f"{os.cpu_count()} CPUs, character {character.name if character else 'mannequin'}):")
    summary = {}
    for name, rs in results.items():
        fps = statistics.median(r["fps"] for r in rs)
        cpu = statistics.median(r["cpu_ms_per_frame"] for r in rs)
        summary[name] = {"fps": fps, "cpu_ms_per_frame": cpu, "runs": rs}
        print(f"  {name:10s} {fps:6.1f} frames/s   {cpu:6.1f} ms CPU per frame")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
