"""Rendering one stimulus in a worker (a local pool process or a Dask worker).

A :class:`RenderJob` is plain data: the two sides' arrays, the render settings and the
instruction. It names no file of the client's: files the settings name (an SMPL-X model, a
character) travel as an :class:`~study.stimuli.render_assets.AssetBundle` that a Dask worker
fetches once and keeps; the local pool shares the client's filesystem and passes none. The worker
renders into a temporary folder of its own and returns the video and poster bytes with the video's
SHA-256 (:class:`RenderedVideo`); the client writes them into the package (``render_pool``).

Workers start through :func:`render.stimulus.init_worker` (the local pool's initializer, the Dask
worker plugin): the worker is an entry point that chooses the headless GL platform before pyrender
is imported, and keeps one avatar / SMPL-X model cache for all the videos it renders.
"""

from __future__ import annotations

import hashlib
import os
import resource
import socket
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from b2f import __version__
from render.conditions import step_body
from render.config import RenderConfig
from render.motion import BodyMotion, SideSpec
from render.stimulus import render_pair_in_worker
from study.stimuli.hashing import BUILD_VERSION
from study.stimuli.instruction import burn_in_instruction
from study.stimuli.render_assets import AssetBundle, materialise

#: what a worker must run to render a job: the toolkit version and the build cache's version
WORKER_VERSION = f"b2f-study {__version__} (build {BUILD_VERSION})"

#: one video at a time per process: a Dask worker with several threads must not share its GL and
#: model cache between two renders
_RENDER_LOCK = threading.Lock()


@dataclass
class SideArrays:
    """One side's motion: body ``root_orient (T, 3)``, ``body_pose (T, 21, 3)``, ``trans (T, 3)``,
    the face as ``arkit (T, ARKIT_DIM)`` (procedural avatar) and ``flame (T, FACE_DIM)`` (SMPL-X mesh);
    ``step_hold`` > 0 turns the body into the step condition."""

    root_orient: np.ndarray
    body_pose: np.ndarray
    trans: np.ndarray
    arkit: np.ndarray
    flame: np.ndarray
    step_hold: int = 0


@dataclass
class RenderJob:
    """Everything a worker needs for one video (``key``: its render input key)."""

    key: str
    left: SideArrays
    right: SideArrays
    render_config: dict[str, Any]
    instruction: str | None = None
    version: str = WORKER_VERSION


@dataclass
class RenderedVideo:
    """A worker's result: the stimulus facts, the MP4 and PNG bytes, who rendered it, how long the
    worker spent on it (``work_s``) and the CPU seconds it took (``cpu_s``: the worker process's
    threads and its ffmpeg)."""

    key: str
    frames: int
    width: int
    height: int
    fps: int
    duration_s: float
    sha256: str
    video: bytes
    poster: bytes
    worker: str
    work_s: float
    cpu_s: float = 0.0


def _side_spec(side: SideArrays) -> SideSpec:
    body = BodyMotion(root_orient=side.root_orient, body_pose=side.body_pose, trans=side.trans)
    if side.step_hold:
        body = step_body(body, hold=side.step_hold)
    return SideSpec(body=body, arkit=side.arkit, flame=side.flame)


def render_job(job: RenderJob, assets: AssetBundle | None = None) -> RenderedVideo:
    """Render ``job`` in this worker and return the video and poster bytes.

    ``assets``: the files the render settings name, materialised once per worker machine and
    substituted for the client's paths (``None``: the client's paths are readable here).
    Raises ``ValueError`` when this worker runs another toolkit version than the client.
    """
    if job.version != WORKER_VERSION:
        raise ValueError(f"worker {socket.gethostname()} runs {WORKER_VERSION}, the client {job.version}: "
                         "install the client's version on every worker")
    with _RENDER_LOCK:
        return _render(job, assets)


def _cpu_s() -> float:
    """CPU seconds of this process and of its ended children (ffmpeg)."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _render(job: RenderJob, assets: AssetBundle | None) -> RenderedVideo:
    t0, cpu0 = time.perf_counter(), _cpu_s()
    settings = dict(job.render_config)
    if assets is not None:
        settings.update(materialise(assets, Path(tempfile.gettempdir()) / "b2f-assets"))
    config = RenderConfig(**settings)
    with tempfile.TemporaryDirectory(prefix="b2f-render-") as tmp:
        video, poster = Path(tmp) / "video.mp4", Path(tmp) / "poster.png"
        info = render_pair_in_worker(_side_spec(job.left), _side_spec(job.right), video, config, poster=poster)
        if job.instruction:
            burn_in_instruction(video, poster, job.instruction, config)
        video_bytes, poster_bytes = video.read_bytes(), poster.read_bytes()
    return RenderedVideo(key=job.key, frames=int(info.frames), width=int(info.width), height=int(info.height),
                         fps=int(round(info.fps)), duration_s=float(info.duration_s),
                         sha256=hashlib.sha256(video_bytes).hexdigest(), video=video_bytes,
                         poster=poster_bytes, worker=f"{socket.gethostname()}:{os.getpid()}",
                         work_s=time.perf_counter() - t0, cpu_s=_cpu_s() - cpu0)
