"""Streaming benchmark: ms per face frame (median, p99) and peak memory, CPU.

Each new body frame -> one face frame from the previous W body frames (W = 50 as in the paper,
90 as the authors' runtime). Modes:

* ``plain``      full forward of the window per frame, last frame kept (what the authors' runtime does)
* ``last``       ``StreamingGenerator``: inference mode, style code computed once, final encoder
                 layer (faithful) and decoder evaluated for the last query only — exact

Dynamic int8 quantisation (``torch.ao.quantization.quantize_dynamic``) was tried and is not
offered: its quantised Linear breaks ``nn.TransformerEncoderLayer``'s forward in torch 2.13.

Weights are random (timings do not depend on their values). Usage::

    python bench/bench_streaming.py [--threads 2] [--frames 300] [--presets paper tiny]
"""

from __future__ import annotations

import argparse
import json
import resource
import time
from pathlib import Path

import numpy as np
import torch

from b2f.config import make_config
from b2f.model import B2F
from b2f.streaming import StreamingGenerator


def _model(preset: str, variant: str) -> B2F:
    torch.manual_seed(0)
    m = B2F(make_config(preset, variant))
    with torch.no_grad():
        for p in m.parameters():
            p.add_(0.02 * torch.randn_like(p))
    return m.eval()


def _time_stream(fn, body: np.ndarray, warmup: int) -> tuple[np.ndarray, np.ndarray]:
    outs, times = [], []
    for t, frame in enumerate(body):
        t0 = time.perf_counter()
        y = fn(t, frame)
        dt = time.perf_counter() - t0
        outs.append(y)
        if t >= warmup:
            times.append(dt * 1e3)
    return np.array(times), np.stack(outs)


def bench(preset: str, variant: str, window: int, frames: int, warmup: int) -> list[dict]:
    m = _model(preset, variant)
    code = np.zeros(m.cfg.style_dim, np.float32)
    code[:: m.cfg.style_classes] = 1
    body = np.random.default_rng(0).normal(size=(frames + warmup, m.cfg.body_dim)).astype(np.float32)
    e = torch.from_numpy(code)[None]
    rows = []

    @torch.inference_mode()
    def plain(t, frame):
        w = torch.from_numpy(body[max(0, t - window + 1):t + 1])[None]
        return m(w, style_embedding=e).face[0, -1].numpy()

    runs = {"plain": plain}
    sg = StreamingGenerator(m, code, window)
    runs["last"] = lambda t, f: sg.push(f)
    ref = None
    for mode, fn in runs.items():
        rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        times, outs = _time_stream(fn, body, warmup)
        rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        ref = outs if ref is None else ref
        rows.append({"preset": preset, "variant": variant, "window": window, "mode": mode,
                     "median_ms": float(np.median(times)), "p99_ms": float(np.percentile(times, 99)),
                     "max_abs_diff": float(np.abs(outs - ref).max()), "peak_rss_mb": rss1 / 1024,
                     "rss_growth_mb": (rss1 - rss0) / 1024})
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--frames", type=int, default=300)
    p.add_argument("--warmup", type=int, default=60)
    p.add_argument("--presets", nargs="+", default=["paper", "tiny"])
    p.add_argument("--variants", nargs="+", default=["fixed", "faithful"])
    p.add_argument("--windows", nargs="+", type=int, default=[50, 90])
    p.add_argument("--json", type=Path, default=None, help="also write the results here")
    a = p.parse_args(argv)
    results: list[dict] = []
    torch.set_num_threads(a.threads)
    print(f"torch {torch.__version__}, {a.threads} threads, {a.frames} timed frames")
    print(f"{'preset':6} {'variant':8} {'W':>3} {'mode':10} {'median ms':>9} {'p99 ms':>8} {'max|diff|':>10} {'peak RSS MB':>11}")
    for preset in a.presets:
        for variant in a.variants:
            for w in a.windows:
                for r in bench(preset, variant, w, a.frames, a.warmup):
                    results.append(r)
                    print(f"{r['preset']:6} {r['variant']:8} {r['window']:>3} {r['mode']:10} {r['median_ms']:9.2f} "
                          f"{r['p99_ms']:8.2f} {r['max_abs_diff']:10.2e} {r['peak_rss_mb']:11.0f}")
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps({"threads": a.threads, "results": results}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
