"""Stage 4b of a build: the render jobs in a process pool (one video per worker at a time) with a
progress bar; each video and poster is moved into place under its content hash when complete."""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

from render.stimulus import init_worker
from study.stimuli.hashing import BuildCache
from study.stimuli.render_plan import Product
from study.stimuli.render_worker import RenderJob, render_job


def finish(job_info: dict[str, Any], video_tmp: Path, poster_tmp: Path, out_dir: Path,
           cache: BuildCache) -> Product:
    """Record a rendered video and poster, then move them into place under their content hash (the
    worker's, computed once)."""
    sha, size = job_info["sha256"], job_info["bytes"]
    video = out_dir / "videos" / f"{sha}.mp4"
    poster = out_dir / "posters" / f"{sha}.png"
    video.parent.mkdir(parents=True, exist_ok=True)
    poster.parent.mkdir(parents=True, exist_ok=True)
    product = Product(key=job_info["key"], sha256=sha, bytes=size, frames=job_info["frames"],
                      width=job_info["width"], height=job_info["height"], fps=job_info["fps"],
                      duration_s=job_info["duration_s"])
    # the record first: a build killed between the two steps leaves a record whose video is
    # missing (re-rendered, ``cached_product`` checks the files), never a finished video without a record
    cache.put("videos", product.key, asdict(product))
    os.replace(poster_tmp, poster)
    os.replace(video_tmp, video)
    return product


def render_all(jobs: list[RenderJob], workers: int, out_dir: Path, cache: BuildCache,
               progress: bool) -> dict[str, Product]:
    """Render ``jobs`` with ``workers`` spawned processes; ``key -> product``."""
    done: dict[str, Product] = {}
    if not jobs:
        return done
    workers = max(1, min(workers, len(jobs)))
    bar = tqdm(total=len(jobs), desc="rendering stimuli", unit="video", disable=not progress)
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"),
                             initializer=init_worker) as pool:
        futures = {pool.submit(render_job, job): job for job in jobs}
        try:
            for fut in as_completed(futures):
                job = futures[fut]
                info = fut.result()
                done[job.key] = finish(info, job.video_tmp, job.poster_tmp, out_dir, cache)
                bar.update(1)
        except BaseException:
            for f in futures:
                f.cancel()
            raise
        finally:
            bar.close()
    return done
