"""Offline generation benchmark: frames/s for a 5,000-frame body sequence (windowed, CPU).

Usage: ``python bench/bench_generate.py [--threads 2] [--frames 5000]``.
"""

from __future__ import annotations

import argparse
import json
import resource
import time
from pathlib import Path

import numpy as np
import torch

from b2f.inference.face_generator import generate_sequence
from b2f.model import B2F
from b2f.model.config import make_config


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--frames", type=int, default=5000)
    p.add_argument("--presets", nargs="+", default=["paper", "tiny"])
    p.add_argument("--variants", nargs="+", default=["fixed", "faithful"])
    p.add_argument("--json", type=Path, default=None, help="also write the results here")
    a = p.parse_args(argv)
    results: list[dict] = []
    torch.set_num_threads(a.threads)
    body = np.random.default_rng(0).normal(size=(a.frames, 144)).astype(np.float32)
    print(f"torch {torch.__version__}, {a.threads} threads, {a.frames} frames, window 90 / overlap 30")
    for preset in a.presets:
        for variant in a.variants:
            torch.manual_seed(0)
            m = B2F(make_config(preset, variant)).eval()
            code = np.zeros(m.cfg.style_code_dim, np.float32)
            code[:: m.cfg.style_classes] = 1
            generate_sequence(m, body[:200], code)  # warm-up
            t0 = time.perf_counter()
            face = generate_sequence(m, body, code)
            dt = time.perf_counter() - t0
            rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            results.append({"preset": preset, "variant": variant, "frames": a.frames, "seconds": dt,
                            "frames_per_s": a.frames / dt, "peak_rss_mb": rss})
            print(f"{preset:6} {variant:8} {a.frames / dt:9.0f} frames/s  ({dt:.2f} s, out {face.shape}, peak RSS {rss:.0f} MB)")
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps({"threads": a.threads, "results": results}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
