"""Benchmark: time to write a synthetic world (issue 2 target: 500 clips x 10 s well under 60 s).

Run: ``.venv/bin/python bench/bench_synth.py [--clips 500] [--duration 10]``. Prints the total
wall time and the median per-clip generation time (without file writing). Numbers on a shared
machine are inflated by other load; the script prints the load average next to them.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

from b2f.synth import generate_world, synth_clip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--clips", type=int, default=500)
    p.add_argument("--duration", type=float, default=10.0)
    p.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = p.parse_args()
    per_clip = []
    for s in range(20):
        t = time.perf_counter()
        synth_clip(s, args.duration)
        per_clip.append(time.perf_counter() - t)
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        generate_world(tmp, args.clips, seed=0, duration_s=args.duration, progress=False)
        total = time.perf_counter() - t
    print(
        f"synth_clip median {1000 * statistics.median(per_clip):.1f} ms per {args.duration:g}-s clip"
    )
    print(
        f"generate_world {args.clips} clips: {total:.1f} s (load average {os.getloadavg()[0]:.1f})"
    )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"clips": args.clips, "duration_s": args.duration,
                                         "total_s": total, "per_clip_ms": 1000 * statistics.median(per_clip),
                                         "load_average": os.getloadavg()[0]}, indent=2))


if __name__ == "__main__":
    main()
