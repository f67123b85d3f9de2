"""Streaming benchmark: ms per face frame (median, p99, p99.9) and memory, CPU, side by side.

Each new body frame -> one face frame from the previous W frames (W = 50 as in the paper, 90 as
the authors' runtime). Modes, all timed in the same process, one after the other, on the same
body stream:

* ``plain``   full forward of the window per frame, last frame kept (what the authors' runtime does)
* ``last``    ``StreamingGenerator`` on the non-causal model (the current path, the baseline):
              inference mode, style code computed once, final encoder layer (faithful) and
              decoder evaluated for the last query only — exact
* ``causal``  ``StreamingGenerator`` on the streaming-exact causal model (F17,
              ``causal_window = W``; fixed variant only): per-layer key/value ring caches, one
              new row per layer per frame — exact w.r.t. that model's full forward
* ``onnx``    the same causal step as one ONNX Runtime call per frame (``backend="onnx"``,
              ``--onnx-threads`` intra-op threads, default ``--threads``)

``ratio`` is the baseline's (``last``) median over the mode's median, measured in the same run.
``CPU`` is the median process CPU time per frame (all threads; on a loaded machine the wall time
also counts the waits for a core, the CPU time does not).
``max|diff|`` is the distance to the mode's own reference: ``plain`` for ``last``; the causal
model's full forward over the first 300 frames for ``causal`` and ``onnx``. RSS is read from
/proc/self/status after each mode (``rss_mb``) and the process's peak so far (``peak_rss_mb``).

Weights are random (timings do not depend on their values; the causal model's quality is
measured by ``b2f evaluate`` on a trained checkpoint, docs/streaming.md). Threads are pinned
(``torch.set_num_threads``, one inter-op thread), every mode is warmed up, and the garbage
collector is frozen for the timed loop. Usage::

    python bench/bench_streaming.py [--threads 2] [--frames 5000] [--presets paper tiny]
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import resource
import time
from pathlib import Path

import numpy as np
import torch

from b2f.inference.streaming import StreamingGenerator
from b2f.model import B2F
from b2f.model.config import make_config

MODES = ("plain", "last", "causal", "onnx")


def _model(preset: str, variant: str, causal_window: int = 0) -> B2F:
    torch.manual_seed(0)
    over = {"causal_window": causal_window} if causal_window else {}
    m = B2F(make_config(preset, variant, **over))
    with torch.no_grad():
        for p in m.parameters():
            p.add_(0.02 * torch.randn_like(p))
    return m.eval()


def _rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def _time_stream(fn, body: np.ndarray, warmup: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame ``(wall ms, process CPU ms)`` of frames ``warmup..`` and all outputs of
    ``fn(frame) -> (53,)``; the garbage collector is frozen while timing."""
    outs = np.empty((len(body), 53), np.float32)
    times = np.empty((len(body) - warmup, 2))
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        for t, frame in enumerate(body):
            t0, c0 = time.perf_counter(), time.process_time()
            y = fn(frame)
            dt, dc = time.perf_counter() - t0, time.process_time() - c0
            outs[t] = y
            if t >= warmup:
                times[t - warmup] = dt * 1e3, dc * 1e3
    finally:
        gc.enable()
        gc.unfreeze()
    return times, outs


def bench(preset: str, variant: str, window: int, frames: int, warmup: int, modes: tuple[str, ...],
          onnx_threads: int = 1, check: int = 300) -> list[dict]:
    m = _model(preset, variant)
    code = np.zeros(m.cfg.style_code_dim, np.float32)
    code[:: m.cfg.style_classes] = 1
    body = np.random.default_rng(0).normal(size=(frames + warmup, m.cfg.body_dim)).astype(np.float32)
    e = torch.from_numpy(code)[None]

    seen = [0]

    @torch.inference_mode()
    def plain(frame):
        t = seen[0]
        seen[0] += 1
        w = torch.from_numpy(body[max(0, t - window + 1):t + 1])[None]
        return m(w, style_embedding=e).face[0, -1].numpy()

    runs = {}
    if "plain" in modes:
        runs["plain"] = (plain, None)
    if "last" in modes:
        sg = StreamingGenerator(m, code, window)
        sg.warmup()
        runs["last"] = (sg.push, None)
    causal = [k for k in ("causal", "onnx") if k in modes] if variant == "fixed" else []
    if causal:
        mc = _model(preset, variant, causal_window=window)
        with torch.inference_mode():
            ref_c = mc(torch.from_numpy(body[:min(check, len(body))])[None], style_embedding=e).face[0].numpy()
    for mode in causal:
        sc = (StreamingGenerator(mc, code) if mode == "causal"
              else StreamingGenerator(mc, code, backend="onnx", threads=onnx_threads))
        sc.warmup()
        runs[mode] = (sc.push, ref_c)
    rows, ref = [], None
    for mode, (fn, own_ref) in runs.items():
        both, outs = _time_stream(fn, body, warmup)
        times = both[:, 0]
        if own_ref is not None:
            diff = float(np.abs(outs[:len(own_ref)] - own_ref).max())
        else:
            ref = outs if ref is None else ref
            diff = float(np.abs(outs - ref).max())
        rows.append({"preset": preset, "variant": variant, "window": window, "mode": mode,
                     "frames": len(times), "median_ms": float(np.median(times)),
                     "p99_ms": float(np.percentile(times, 99)), "p999_ms": float(np.percentile(times, 99.9)),
                     "max_ms": float(times.max()), "cpu_median_ms": float(np.median(both[:, 1])),
                     "max_abs_diff": diff, "rss_mb": _rss_mb(),
                     "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024})
    base = next((r for r in rows if r["mode"] == "last"), None)
    for r in rows:
        r["ratio_to_last"] = base["median_ms"] / r["median_ms"] if base else None
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--frames", type=int, default=5000, help="timed frames per mode (after warm-up)")
    p.add_argument("--warmup", type=int, default=200)
    p.add_argument("--presets", nargs="+", default=["paper", "tiny"])
    p.add_argument("--variants", nargs="+", default=["fixed", "faithful"])
    p.add_argument("--windows", nargs="+", type=int, default=[50, 90])
    p.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES))
    p.add_argument("--onnx-threads", type=int, default=None, help="ONNX Runtime threads (default: --threads)")
    p.add_argument("--json", type=Path, default=None, help="also write the results here")
    a = p.parse_args(argv)
    if a.frames < 1 or a.warmup < 0 or a.threads < 1:
        p.error("--frames and --threads must be >= 1, --warmup >= 0")
    torch.set_num_threads(a.threads)
    torch.set_num_interop_threads(1)
    results: list[dict] = []
    load = os.getloadavg()
    print(f"torch {torch.__version__}, {a.threads} threads, {a.frames} timed frames per mode after "
          f"{a.warmup} warm-up; load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    print(f"{'preset':6} {'variant':8} {'W':>3} {'mode':7} {'median':>7} {'p99':>7} {'p99.9':>7} "
          f"{'ratio':>6} {'CPU':>6} {'max|diff|':>9} {'RSS MB':>7}")
    for preset in a.presets:
        for variant in a.variants:
            for w in a.windows:
                for r in bench(preset, variant, w, a.frames, a.warmup, tuple(a.modes), a.onnx_threads or a.threads):
                    results.append(r)
                    ratio = f"{r['ratio_to_last']:6.2f}" if r["ratio_to_last"] else f"{'':6}"
                    print(f"{r['preset']:6} {r['variant']:8} {r['window']:>3} {r['mode']:7} {r['median_ms']:7.2f} "
                          f"{r['p99_ms']:7.2f} {r['p999_ms']:7.2f} {ratio} {r['cpu_median_ms']:6.2f} "
                          f"{r['max_abs_diff']:9.1e} "
                          f"{r['rss_mb']:7.0f}", flush=True)
    end = os.getloadavg()
    print(f"load average at the end {end[0]:.2f} {end[1]:.2f} {end[2]:.2f}")
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps({"threads": a.threads, "onnx_threads": a.onnx_threads or a.threads,
                                      "frames": a.frames, "warmup": a.warmup,
                                      "load_start": load, "load_end": end, "results": results}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
