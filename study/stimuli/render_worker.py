"""Rendering one stimulus in a worker process (the builder's process pool runs these).

The pool is the renderer's own (:func:`render.stimulus.init_worker` as the initializer): the
worker is an entry point that chooses the headless GL platform before pyrender is imported, and
keeps one avatar / SMPL-X model cache for all the videos it renders. A job writes its video and
poster to temporary paths and returns their facts with the video's SHA-256 (computed once); the
builder moves them into place under that hash, so a killed build never leaves a half-written file
in the package.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from contracts.files import sha256_file
from render.conditions import step_body
from render.config import RenderConfig
from render.motion import BodyMotion, SideSpec
from render.stimulus import render_pair_in_worker
from study.stimuli.instruction import burn_in_instruction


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
    """Everything a worker needs for one video."""

    key: str
    left: SideArrays
    right: SideArrays
    video_tmp: Path
    poster_tmp: Path
    render_config: dict[str, Any]
    instruction: str | None = None


def _side_spec(side: SideArrays):
    body = BodyMotion(root_orient=side.root_orient, body_pose=side.body_pose, trans=side.trans)
    if side.step_hold:
        body = step_body(body, hold=side.step_hold)
    return SideSpec(body=body, arkit=side.arkit, flame=side.flame)


def render_job(job: RenderJob) -> dict[str, Any]:
    """Render ``job`` to its temporary paths; return the stimulus facts (frames, size, fps,
    ``sha256`` and ``bytes`` of the final video)."""
    config = RenderConfig(**job.render_config)
    info = render_pair_in_worker(_side_spec(job.left), _side_spec(job.right), job.video_tmp, config,
                                 poster=job.poster_tmp)
    sha, size = info.sha256, info.bytes
    if job.instruction:
        burn_in_instruction(job.video_tmp, job.poster_tmp, job.instruction, config)
        sha, size = sha256_file(job.video_tmp), job.video_tmp.stat().st_size  # the burnt-in video
    return {"key": job.key, "frames": int(info.frames), "width": int(info.width),
            "height": int(info.height), "fps": int(round(info.fps)), "duration_s": float(info.duration_s),
            "sha256": sha, "bytes": int(size)}
