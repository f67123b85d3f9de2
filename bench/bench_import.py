"""Benchmark: ``b2f import-motion`` speed on a 60 s, 120 fps BVH, beside loading a Motion-X .npy.

Writes a synthetic CMU-style BVH (``b2f.mocap.synthetic_bvh``, 7201 frames, 31 joints, cm, y up),
imports it (parse, retarget, resample to 30 fps) and loads the same-length Motion-X ``.npy``
(1801 frames at 30 fps) as the anchor. Prints medians of ``--repeats`` runs: import time, source
frames per second imported, and the .npy load time.

Usage::

    python bench/bench_import.py [--seconds 60] [--fps 120] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--fps", type=float, default=120.0)
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args(argv)

    from b2f.mocap import import_motion, write_motion_clip
    from b2f.mocap.bvh_reader import read_bvh
    from b2f.mocap.synthetic_bvh import make_bvh
    from b2f.motion.motionx import load_clip

    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "walk.bvh"
        t0 = time.perf_counter()
        synth = make_bvh("cmu", fps=args.fps, seconds=args.seconds)
        src.write_text(synth.text)
        gen_s = time.perf_counter() - t0
        n_src = len(synth.positions)
        clip = import_motion(src)
        npy = write_motion_clip(clip, Path(tmp) / "walk.npy")
        parse_s = _median_time(lambda: read_bvh(src), args.repeats)
        import_s = _median_time(lambda: import_motion(src), args.repeats)
        load_s = _median_time(lambda: load_clip(npy), args.repeats)
    size_mb = len(synth.text) / 1e6
    print(f"source: {n_src} frames at {args.fps:g} fps ({args.seconds:g} s), {size_mb:.1f} MB BVH "
          f"(generated in {gen_s:.1f} s)")
    print(f"parse BVH:         {parse_s * 1e3:8.1f} ms")
    print(f"import-motion:     {import_s * 1e3:8.1f} ms  = {n_src / import_s:9.0f} source frames/s "
          f"({clip.n_frames} output frames, {clip.n_frames / import_s:.0f} output frames/s)")
    print(f"load Motion-X npy: {load_s * 1e3:8.1f} ms  = {clip.n_frames / load_s:9.0f} frames/s (anchor)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
