"""Stage 4a of a build: each stimulus's arrays and render key, the videos found up to date in
the build cache (the package's own, then the shared one), and the render jobs left to do."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from b2f import __version__
from contracts.arkit import ARKIT_DIM
from contracts.face import FACE_DIM
from study.stimuli.face_track import fit_face_length
from study.stimuli.faces import Faces
from study.stimuli.hashing import BUILD_VERSION, BuildCache, file_matches, input_key
from study.stimuli.inputs import BuildInputs
from study.stimuli.render_settings import character_key
from study.stimuli.render_worker import RenderJob, SideArrays
from study.stimuli.shared_cache import SharedCache
from study.stimuli.stimulus_jobs import SidePlan, StimulusJob


@dataclass
class Product:
    """A rendered (or cached) video: its record fields."""

    key: str
    sha256: str
    bytes: int
    frames: int
    width: int
    height: int
    fps: int
    duration_s: float


def side_arrays(side: SidePlan, inputs: BuildInputs, faces: Faces) -> tuple[str, SideArrays]:
    """The side's cache key and its arrays (the face fitted to the body's length)."""
    clip = inputs.clips[side.clip]
    n = clip.n_frames
    hold = inputs.config.catch.hold_frames if side.condition == "step" else 0
    if side.face_clip is None:  # static / step: the neutral face
        face_key = "neutral"
        arkit = np.zeros((n, ARKIT_DIM), dtype=np.float32)
        face = np.zeros((n, FACE_DIM), dtype=np.float32)
    else:
        face_key, arkit, face = faces.arkit(side.face_clip, side.style, side.system)
        arkit, face = fit_face_length(arkit, n), fit_face_length(face, n)
    key = input_key(condition=side.condition, body=clip.key, face=face_key, hold=hold, frames=n)
    return key, SideArrays(clip.root_orient, clip.body_pose, clip.trans, arkit, face, step_hold=hold)


def cached_product(key: str, out_dir: Path, cache: BuildCache, verify: bool) -> Product | None:
    """The cache's record of ``key`` when its video and poster are present (and match)."""
    rec = cache.get("videos", key)
    if rec is None:
        return None
    try:
        product = Product(**rec)
    except TypeError:
        return None
    video = out_dir / "videos" / f"{product.sha256}.mp4"
    poster = out_dir / "posters" / f"{product.sha256}.png"
    if not poster.is_file() or not file_matches(video, product.bytes, product.sha256 if verify else None):
        return None
    return product


def shared_product(key: str, out_dir: Path, cache: BuildCache, shared: SharedCache) -> Product | None:
    """``key``'s video and poster copied from the shared cache into the package (and recorded in
    its own cache), or ``None`` when the shared cache lacks them."""
    rec = shared.record(key)
    try:
        product = None if rec is None else Product(**rec)
    except TypeError:
        return None
    if product is None or product.key != key:
        return None
    video = out_dir / "videos" / f"{product.sha256}.mp4"
    poster = out_dir / "posters" / f"{product.sha256}.png"
    if shared.fetch(key, video, poster) is None:
        return None
    cache.put("videos", key, asdict(product))
    return product


def plan_renders(jobs: list[StimulusJob], inputs: BuildInputs, faces: Faces, out_dir: Path,
                 cache: BuildCache, verify: bool, shared: SharedCache | None = None,
                 ) -> tuple[list[str], dict[str, RenderJob], dict[str, Product]]:
    """The render key of every stimulus (in ``jobs`` order), the jobs still to render and the
    products found up to date (each key once), in the package or else in ``shared``."""
    render_key_base = dict(render=inputs.render_config, toolkit=__version__, build=BUILD_VERSION)
    character = character_key(inputs.render_config)
    if character is not None:  # the file's content, not only its path, decides the videos
        render_key_base["character"] = character
    keys: list[str] = []
    pending: dict[str, RenderJob] = {}
    products: dict[str, Product] = {}
    for job in jobs:
        key_a, arr_a = side_arrays(job.side_a, inputs, faces)
        key_b, arr_b = side_arrays(job.side_b, inputs, faces)
        key = input_key(**render_key_base, left=key_a, right=key_b, instruction=job.instruction)
        keys.append(key)
        if key in products or key in pending:
            continue
        hit = cached_product(key, out_dir, cache, verify)
        if hit is None and shared is not None:
            hit = shared_product(key, out_dir, cache, shared)
        if hit is not None:
            products[key] = hit
            continue
        pending[key] = RenderJob(key=key, left=arr_a, right=arr_b, render_config=inputs.render_config,
                                 instruction=job.instruction)
    return keys, pending, products
