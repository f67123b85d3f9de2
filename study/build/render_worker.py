"""Rendering one stimulus in a worker process (the builder's process pool runs these).

The worker is an entry point: its initializer chooses the headless GL platform before pyrender
is imported. A job writes its video and poster to temporary paths; the builder hashes them and
moves them into place, so a killed build never leaves a half-written file in the package.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np


@dataclass
class SideArrays:
    """One side's motion: body ``root_orient (T, 3)``, ``body_pose (T, 21, 3)``, ``trans (T, 3)``,
    the face as ``arkit (T, 51)`` (procedural avatar) and ``flame (T, 53)`` (SMPL-X mesh);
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


def init_worker() -> None:
    """Process-pool initializer: the worker is an entry point, so it picks the GL platform
    (EGL with a GPU, else OSMesa, unless ``PYOPENGL_PLATFORM`` is set)."""
    from render.gl import configure

    configure()


def _side_spec(side: SideArrays):
    from render.conditions import step_body
    from render.motion import BodyMotion, SideSpec

    body = BodyMotion(root_orient=side.root_orient, body_pose=side.body_pose, trans=side.trans)
    if side.step_hold:
        body = step_body(body, hold=side.step_hold)
    return SideSpec(body=body, arkit=side.arkit, flame=side.flame)


def render_job(job: RenderJob) -> dict[str, Any]:
    """Render ``job`` to its temporary paths; return the stimulus facts (frames, size, fps, ...)."""
    from render.config import RenderConfig
    from render.stimulus import render_pair

    config = RenderConfig(**job.render_config)
    info = render_pair(_side_spec(job.left), _side_spec(job.right), job.video_tmp, config,
                       poster=job.poster_tmp)
    if job.instruction:
        from study.build.instruction import burn_in_instruction

        burn_in_instruction(job.video_tmp, job.poster_tmp, job.instruction, config)
    return {"key": job.key, "frames": int(info.frames), "width": int(info.width),
            "height": int(info.height), "fps": int(round(info.fps)), "duration_s": float(info.duration_s)}
