"""Stage 4b of a build: the render jobs fanned out to an engine (a local process pool, or a Dask
cluster through ``study.stimuli.dask_engine``) with a progress bar; each result is written into the
package (record first, then poster and video, each atomic) and to the shared cache as it arrives.

An engine is a context manager with ``submit(job) -> future``, ``completed(futures)`` (futures as
they finish), ``result(future) -> RenderedVideo`` and ``workers()`` (how many render now).
"""

from __future__ import annotations

import logging
import time
from collections import Counter
from collections.abc import Iterator
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Protocol

from tqdm.auto import tqdm

from contracts.files import atomic_write_bytes
from render.stimulus import gl_threads_for, init_worker
from study.stimuli.hashing import BuildCache
from study.stimuli.render_plan import Product
from study.stimuli.render_worker import RenderedVideo, RenderJob, render_job
from study.stimuli.shared_cache import SharedCache

logger = logging.getLogger(__name__)


class Engine(Protocol):
    """Where render jobs run."""

    def __enter__(self) -> Engine: ...
    def __exit__(self, *exc: object) -> None: ...
    def submit(self, job: RenderJob) -> Any: ...
    def completed(self, futures: list[Any]) -> Iterator[Any]: ...
    def result(self, future: Any) -> RenderedVideo: ...
    def workers(self) -> int: ...


class LocalPool:
    """``workers`` spawned processes on this machine (they share its filesystem: no assets);
    llvmpipe rasterises in the rendering thread when they fill the CPUs (``gl_threads_for``)."""

    def __init__(self, workers: int) -> None:
        self.n = max(1, workers)
        self.pool: ProcessPoolExecutor | None = None

    def __enter__(self) -> LocalPool:
        self.pool = ProcessPoolExecutor(max_workers=self.n, mp_context=get_context("spawn"),
                                        initializer=init_worker, initargs=(gl_threads_for(self.n),))
        return self

    def __exit__(self, *exc: object) -> None:
        assert self.pool is not None
        self.pool.shutdown(wait=True, cancel_futures=True)

    def submit(self, job: RenderJob) -> Future:
        assert self.pool is not None
        return self.pool.submit(render_job, job, None)

    def completed(self, futures: list[Future]) -> Iterator[Future]:
        return as_completed(futures)

    def result(self, future: Future) -> RenderedVideo:
        return future.result()

    def workers(self) -> int:
        return self.n


def finish(result: RenderedVideo, out_dir: Path, cache: BuildCache,
           shared: SharedCache | None = None) -> Product:
    """Record a rendered video, then write its poster and video under their content hash."""
    product = Product(key=result.key, sha256=result.sha256, bytes=len(result.video), frames=result.frames,
                      width=result.width, height=result.height, fps=result.fps, duration_s=result.duration_s)
    # the record first: a build killed between the steps leaves a record whose video is missing
    # (re-rendered, ``cached_product`` checks the files), never a finished video without a record
    cache.put("videos", product.key, asdict(product))
    atomic_write_bytes(out_dir / "posters" / f"{product.sha256}.png", result.poster)
    atomic_write_bytes(out_dir / "videos" / f"{product.sha256}.mp4", result.video)
    if shared is not None:
        shared.put(product, result.video, result.poster)
    return product


@dataclass
class RenderReport:
    """What :func:`render_all` did.

    products : ``key -> product`` of every video received.
    arrivals : the keys in the order their results arrived (each once unless a result came twice).
    arrived_s : when each arrived, seconds after the engine's start.
    per_worker : videos received from each worker (``host:pid``).
    start_s : starting the engine (connecting, registering the worker set-up).
    wall_s : from the engine's start to the last result written.
    client_s : time the client spent submitting, receiving and writing (its per-job overhead).
    work_s : the workers' own time on the jobs, summed; cpu_s : their CPU seconds, summed.
    received_bytes : video and poster bytes received.
    """

    products: dict[str, Product] = field(default_factory=dict)
    arrivals: list[str] = field(default_factory=list)
    arrived_s: list[float] = field(default_factory=list)
    per_worker: Counter = field(default_factory=Counter)
    start_s: float = 0.0
    wall_s: float = 0.0
    client_s: float = 0.0
    work_s: float = 0.0
    cpu_s: float = 0.0
    received_bytes: int = 0


def _throughput(per_worker: Counter, started: float, workers: int) -> str:
    minutes = max(time.perf_counter() - started, 1e-9) / 60
    rates = [n / minutes for n in per_worker.values()]
    return f"{workers} workers, {min(rates):.1f}-{max(rates):.1f} videos/min each"


def render_all(jobs: list[RenderJob], engine: Engine, out_dir: Path, cache: BuildCache,
               progress: bool, shared: SharedCache | None = None) -> RenderReport:
    """Render ``jobs`` on ``engine`` (entered here) and write each result as it arrives.

    Each job is submitted once; a result is written the moment it arrives, so a build that
    stops part-way keeps every video it received (the cache resumes it). The bar shows videos
    done of the total, the ETA and each worker's videos per minute."""
    report = RenderReport()
    if not jobs:
        return report
    bar = tqdm(total=len(jobs), desc="rendering stimuli", unit="video", disable=not progress)
    started = time.perf_counter()
    with engine:
        report.start_s = time.perf_counter() - started
        t0 = time.perf_counter()
        futures = [engine.submit(job) for job in jobs]
        report.client_s += time.perf_counter() - t0
        try:
            for fut in engine.completed(futures):
                t0 = time.perf_counter()
                result = engine.result(fut)
                report.products[result.key] = finish(result, out_dir, cache, shared)
                report.client_s += time.perf_counter() - t0
                report.arrivals.append(result.key)
                report.arrived_s.append(time.perf_counter() - started)
                report.per_worker[result.worker] += 1
                report.work_s += result.work_s
                report.cpu_s += result.cpu_s
                report.received_bytes += len(result.video) + len(result.poster)
                bar.set_postfix_str(_throughput(report.per_worker, started, engine.workers()), refresh=False)
                bar.update(1)
        except BaseException:
            for f in futures:
                f.cancel()
            raise
        finally:
            bar.close()
    report.wall_s = time.perf_counter() - started
    logger.info("rendered %d videos on %d workers in %.1f s (client %.2f s per video)", len(report.arrivals),
                len(report.per_worker), report.wall_s, report.client_s / len(report.arrivals))
    return report
