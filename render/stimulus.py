"""Python API of the renderer, used by the stimulus builder.

``render_pair(left, right, out_mp4, config, poster)`` renders one side-by-side stimulus (left =
"A", right = "B") of two :class:`SideSpec` of the same body motion and returns
:class:`StimulusInfo`. ``render_many`` renders many pairs in a process pool. Rendering needs a
headless GL platform chosen by the entry point (:func:`render.gl.configure`); pyrender is only
imported when rendering starts.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import multiprocessing
import os
import threading
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from PIL import Image, ImageDraw, ImageFont
from tqdm import tqdm

from b2f.motion.fk import forward_kinematics
from b2f.motion.skeleton import SMPLX_JOINT_NAMES, default_skeleton
from render.avatar import Avatar, AvatarMotion
from render.avatar.expressions import EXPRESSIONS, expression_weights
from render.character.motion import CharacterMotion
from render.character.rig import load_rig, rig_key
from render.closeup import inset_poses
from render.compose import Compositor, Stage, fit_camera, fit_points, head_box, main_camera_pose
from render.config import RenderConfig
from render.gl import configure, require_configured, usable_cpus
from render.motion import BodyMotion, SideSpec
from render.smplx_mesh import SmplxModel, SmplxMotion
from render.video import VideoWriter, write_png

logger = logging.getLogger(__name__)

__all__ = [
    "BodyMotion", "SideSpec", "StimulusInfo", "PairJob", "PairRenderer", "gl_context", "render_pair",
    "render_pair_frames", "render_many", "render_expression_sheet", "init_worker", "render_pair_in_worker",
]  # fmt: skip


@dataclass
class StimulusInfo:
    """Facts about a rendered stimulus (the manifest's per-video fields).

    ``render_s``: seconds spent building frames (FK, meshes, GL, composition);
    ``encode_s``: seconds the encoder held the pipeline (pipe writes and ffmpeg's finish).
    """

    path: Path
    frames: int
    width: int
    height: int
    fps: int
    duration_s: float
    sha256: str
    bytes: int
    render_s: float
    encode_s: float
    poster: Path | None = None


def _fk(skeleton, body: BodyMotion, jaw: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    with torch.no_grad():
        fk = forward_kinematics(skeleton, body.root_orient, body.body_pose, body.trans, jaw_pose=jaw)
    return fk.positions.double().numpy(), fk.rotations.double().numpy()


@dataclass
class _Cache:
    """Avatars and SMPL-X models reused across the sides and pairs of one process."""

    avatars: dict = field(default_factory=dict)
    smplx: dict = field(default_factory=dict)
    characters: dict = field(default_factory=dict)
    #: the GL contexts kept open (no per-video context, shader compilation or texture uploads),
    #: one per thread and context size: a context is current in the thread that made it
    contexts: dict = field(default_factory=dict)

    def context(self, config: RenderConfig):
        """A GL context for ``config`` in this thread: the kept one when it fits, else a new one
        (kept; one of another size made by this thread is closed)."""
        from render.scene import ssaa_factor  # pyrender: only after render.gl.configure()

        k = ssaa_factor(config.aa_samples) if config.antialias == "ssaa" else 1
        size = (k * max(config.width, config.inset_size), k * max(config.height, config.inset_size),
                config.aa_samples if config.antialias == "msaa" else 1)
        thread = threading.get_ident()
        held = self.contexts.get(thread)
        if held is None or held[0] != size:
            if held is not None:
                held[1].__exit__(None, None, None)
            held = self.contexts[thread] = (size, gl_context(config).__enter__())
        return held[1]

    def close(self) -> None:
        """Release the GL context this thread keeps (if any)."""
        held = self.contexts.pop(threading.get_ident(), None)
        if held is not None:
            held[1].__exit__(None, None, None)


def character_rig(config: RenderConfig, cache: _Cache | None = None):
    """The :class:`render.character.rig.CharacterRig` of ``config.character`` (cached per file
    content and mapping)."""
    cache = cache or _Cache()
    key = (str(config.character), str(config.character_mapping), rig_key(config.character, config.character_mapping))
    if key not in cache.characters:
        cache.characters[key] = load_rig(config.character, config.character_mapping)
    return cache.characters[key]


def side_motion(spec: SideSpec, config: RenderConfig, cache: _Cache | None = None):
    """The per-frame mesh source of one side: an ``AvatarMotion``, with ``config.smplx_model``
    an ``SmplxMotion``, with ``config.character`` a ``CharacterMotion``."""
    cache = cache or _Cache()
    if config.character is not None:
        if spec.arkit is None:
            raise ValueError(f"{config.character}: a character needs ARKit weights (T, 51) for each side")
        return CharacterMotion(character_rig(config, cache), spec.body, spec.arkit, skeleton=spec.skeleton,
                               body_keep=config.body_view_keep)
    if config.smplx_model is not None:
        if spec.flame is None:
            raise ValueError("the SMPL-X mesh needs the FLAME face (T, 53) of each side, not ARKit weights")
        key = str(config.smplx_model)
        if key not in cache.smplx:
            cache.smplx[key] = SmplxModel.load(config.smplx_model)
        return SmplxMotion(cache.smplx[key], spec.body, spec.flame, color=config.skin)

    if spec.arkit is None:
        raise ValueError("the procedural avatar needs ARKit weights (T, 51) for each side")
    skeleton = spec.skeleton if spec.skeleton is not None else default_skeleton()
    key = None if spec.skeleton is None else (skeleton.names, skeleton.rest_joints.tobytes())
    if key not in cache.avatars:
        cache.avatars[key] = Avatar(skeleton, config)
    avatar = cache.avatars[key]
    pos, rot = _fk(skeleton, spec.body)
    return AvatarMotion(avatar, pos, rot, spec.arkit)


class PairRenderer:
    """Renders the composed frames of one pair inside an ``OffscreenContext``.

    Both sides share the main camera's heading and floor (from the left body), and each
    camera follows its own side's root, so identical bodies give identical body pixels.
    """

    def __init__(self, left: SideSpec, right: SideSpec, config: RenderConfig, cache: _Cache | None = None) -> None:
        if left.n_frames != right.n_frames:
            raise ValueError(f"pair sides differ in length: {left.n_frames} vs {right.n_frames} frames")

        self.config = config
        cache = cache or _Cache()
        self.motions = [side_motion(s, config, cache) for s in (left, right)]
        m0 = self.motions[0]
        self.stage = Stage.from_motion(m0.positions, m0.rotations, m0.skeleton.names)
        self.compositor = Compositor(config)
        self.n_frames = left.n_frames
        self.fit = None
        if config.camera_fit == "motion":  # both sides' whole motion, each around its own root
            pts = [fit_points(m.positions, m.skeleton.names, self.stage.floor_y) for m in self.motions]
            self.fit = fit_camera(self.stage, np.concatenate([p for p, _ in pts]), np.concatenate([r for _, r in pts]), config)

    def main_pose(self, side: int, i: int) -> np.ndarray:
        """``(4, 4)`` main camera of ``side`` (0 left, 1 right) at frame ``i``."""
        return main_camera_pose(self.stage, self.motions[side].positions[i, 0], self.config, self.fit)

    def shadow_points(self, side: int, i: int) -> np.ndarray | None:
        """``(3, 3)`` world pelvis, left and right foot of ``side`` at frame ``i`` (contact shadows)."""
        m = self.motions[side]
        names = m.skeleton.names
        if not all(n in names for n in _SHADOW_JOINTS):
            return None
        return m.positions[i, [names.index(n) for n in _SHADOW_JOINTS]]

    def head_center(self, side: int, i: int) -> np.ndarray:
        """World head centre ``(3,)`` of ``side`` at frame ``i``."""
        return self.motions[side].head_center(i)

    def inset_poses(self, side: int) -> np.ndarray:
        """``(T, 4, 4)`` face close-up camera of ``side`` (``render.closeup``), computed once."""
        if not hasattr(self, "_insets"):
            self._insets: dict[int, np.ndarray] = {}
        if side not in self._insets:
            self._insets[side] = inset_poses(self.motions[side], self.config)
        return self._insets[side]

    def face_box(self, side: int, i: int) -> tuple[int, int, int, int]:
        """``(x0, y0, x1, y1)`` pixels of the head in ``side``'s main view at frame ``i``."""
        return head_box(self.head_center(side, i), self.main_pose(side, i), self.config)

    def frames(self, gl) -> Iterator[np.ndarray]:
        """Yield ``(height, 2 * width, 3)`` uint8 frames."""
        # pyrender: only after the entry point's render.gl.configure()
        from render.scene import StageScene

        c = self.config
        stage = StageScene(c, textures=gl.textures)
        for m in self.motions:
            v, n = m.frame(0)
            stage.add_side(m.faces, m.colors, v, n, getattr(m, "double_sided", False),
                           parts=getattr(m, "parts", None), head_mask=getattr(m, "head_mask", None),
                           body_parts=getattr(m, "body_parts", None))
        stage.set_stage(self.stage.heading, self.stage.floor_y)
        insets = [self.inset_poses(k) for k in range(len(self.motions))]
        for i in range(self.n_frames):
            images = []
            for k, m in enumerate(self.motions):
                v, n = m.frame(i)
                stage.set_frame(gl, k, v, n, self.main_pose(k, i), insets[k][i], self.shadow_points(k, i))
                root = m.positions[i, 0, [0, 2]]
                # side B of a pair with one body (the common case) renders only what differs
                main = (stage.render_main_like(gl, k, 0, images[0][0], root_xz=root) if k
                        else stage.render_main(gl, k, root_xz=root))
                inset = (stage.render_inset_like(gl, k, 0, images[0][1], c.inset_size) if k
                         else stage.render_inset(gl, k, c.inset_size))
                images.append((main, inset))
            yield self.compositor.compose(images[0], images[1])


def gl_context(config: RenderConfig):
    """An ``OffscreenContext`` large enough for ``config`` (needs a configured GL platform)."""
    require_configured()
    # pyrender: only after the entry point's render.gl.configure()
    from render.scene import OffscreenContext, ssaa_factor

    k = ssaa_factor(config.aa_samples) if config.antialias == "ssaa" else 1
    samples = config.aa_samples if config.antialias == "msaa" else 1
    return OffscreenContext(k * max(config.width, config.inset_size), k * max(config.height, config.inset_size), samples=samples)


def render_pair_frames(left: SideSpec, right: SideSpec, config: RenderConfig | None = None) -> np.ndarray:
    """All composed frames of a pair in memory: ``(T, height, 2 * width, 3)`` uint8."""
    config = config or RenderConfig()
    pair = PairRenderer(left, right, config)
    with gl_context(config) as gl:
        return np.stack([f.copy() for f in pair.frames(gl)])


def render_pair(
    left: SideSpec,
    right: SideSpec,
    out_mp4: str | Path,
    config: RenderConfig | None = None,
    poster: str | Path | None = None,
    _cache: _Cache | None = None,
) -> StimulusInfo:
    """Render a side-by-side stimulus (``left`` labelled "A", ``right`` "B") to ``out_mp4``.

    Parameters
    ----------
    left, right : the two sides (same number of frames ``T``).
    out_mp4 : target file (written atomically).
    config : layout, look and encoding; default :class:`RenderConfig`.
    poster : optional PNG path for the middle frame.

    Returns
    -------
    StimulusInfo with frames, size, fps, duration, sha256 and bytes of the MP4, timings.
    """
    config = config or RenderConfig()
    out_mp4 = Path(out_mp4)
    pair = PairRenderer(left, right, config, _cache)
    width, height = config.frame_size
    mid = pair.n_frames // 2
    poster_frame = None
    render_s = 0.0
    context = contextlib.nullcontext(_cache.context(config)) if _cache is not None else gl_context(config)
    with context as gl, VideoWriter(out_mp4, width, height, config) as writer:
        frames = pair.frames(gl)
        for i in range(pair.n_frames):
            t0 = time.perf_counter()
            frame = next(frames)
            render_s += time.perf_counter() - t0
            if i == mid:
                poster_frame = frame.copy()
            writer.write(frame)
    if poster is not None and poster_frame is not None:
        write_png(poster_frame, poster)
    data = out_mp4.read_bytes()
    info = StimulusInfo(
        path=out_mp4, frames=writer.frames, width=width, height=height, fps=config.fps,
        duration_s=writer.frames / config.fps, sha256=hashlib.sha256(data).hexdigest(), bytes=len(data),
        render_s=render_s, encode_s=writer.encode_s, poster=Path(poster) if poster is not None else None,
    )  # fmt: skip
    logger.info("%s: %d frames, render %.1fs, encode %.1fs", out_mp4.name, info.frames, render_s, writer.encode_s)
    return info


@dataclass
class PairJob:
    """One stimulus for :func:`render_many`."""

    left: SideSpec
    right: SideSpec
    out_mp4: Path
    config: RenderConfig = field(default_factory=RenderConfig)
    poster: Path | None = None


_WORKER_CACHE: _Cache | None = None


def gl_threads_for(workers: int) -> int | None:
    """llvmpipe rasteriser threads for each of ``workers`` render processes: 0 (rasterise in the
    rendering thread) when the workers alone fill the usable CPUs (its worker threads then only
    add hand-offs: about 20 % more CPU per frame, measured in ``bench/render_speed.py``), else
    ``None`` (Mesa's default, one per CPU)."""
    return 0 if workers >= usable_cpus() else None


def init_worker(gl_threads: int | None = None) -> None:
    """Process-pool initializer of every render pool (``render_many``, the study builder): the
    worker is an entry point, so it picks the GL platform (EGL with a GPU, else OSMesa, unless
    ``PYOPENGL_PLATFORM`` is set) and starts the process's avatar / SMPL-X model cache.
    ``gl_threads`` (:func:`gl_threads_for`) sets ``LP_NUM_THREADS`` unless it is set already."""
    global _WORKER_CACHE

    if gl_threads is not None:
        os.environ.setdefault("LP_NUM_THREADS", str(gl_threads))
    configure()
    _WORKER_CACHE = _Cache()


def render_pair_in_worker(left: SideSpec, right: SideSpec, out_mp4: str | Path,
                          config: RenderConfig | None = None, poster: str | Path | None = None) -> StimulusInfo:
    """:func:`render_pair` with the worker process's cache (set up by :func:`init_worker`), so the
    avatars and SMPL-X models are built once per worker, not once per video."""
    global _WORKER_CACHE
    if _WORKER_CACHE is None:
        _WORKER_CACHE = _Cache()
    return render_pair(left, right, out_mp4, config, poster, _cache=_WORKER_CACHE)


def _run_job(job: PairJob) -> StimulusInfo:
    return render_pair_in_worker(job.left, job.right, job.out_mp4, job.config, job.poster)


def render_many(jobs: Sequence[PairJob], workers: int = 1) -> list[StimulusInfo]:
    """Render many pairs; ``workers > 1`` uses a spawn process pool (one GL context each).

    Results are in the order of ``jobs``. With ``workers == 1`` the jobs run in this process,
    whose entry point must have called :func:`render.gl.configure`.
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if workers == 1 or len(jobs) <= 1:
        cache = _Cache()
        try:
            return [render_pair(j.left, j.right, j.out_mp4, j.config, j.poster, _cache=cache)
                    for j in tqdm(jobs, desc="render", unit="video")]
        finally:
            cache.close()

    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=init_worker,
                             initargs=(gl_threads_for(workers),)) as pool:
        return list(tqdm(pool.map(_run_job, jobs), total=len(jobs), desc="render", unit="video"))


def render_expression_sheet(
    out_png: str | Path,
    config: RenderConfig | None = None,
    names: Sequence[str] | None = None,
    tile: int | None = None,
) -> Path:
    """A contact sheet of face close-ups (the study's inset view) of reference expressions.

    Parameters
    ----------
    out_png : target PNG.
    config : look; ``tile`` defaults to ``config.inset_size`` (the study's resolution).
    names : expressions from :data:`render.avatar.expressions.EXPRESSIONS` (default: all six).
    """
    config = config or RenderConfig()
    names = list(names or EXPRESSIONS)
    tile = tile or config.inset_size
    t = len(names)
    body = BodyMotion(np.zeros((t, 3)), _relaxed_arms(t), np.zeros((t, 3)))
    spec = SideSpec(body, np.stack([expression_weights(n) for n in names]))
    pair = PairRenderer(spec, spec, config)
    # pyrender: only after the entry point's render.gl.configure()
    from render.scene import StageScene

    m = pair.motions[0]
    insets = pair.inset_poses(0)
    tiles = []
    with gl_context(config) as gl:
        v, n = m.frame(0)
        scene = StageScene(config)
        scene.add_side(m.faces, m.colors, v, n, getattr(m, "double_sided", False),
                       parts=getattr(m, "parts", None), head_mask=getattr(m, "head_mask", None))
        scene.set_stage(pair.stage.heading, pair.stage.floor_y)
        for i in range(t):
            v, n = m.frame(i)
            scene.set_frame(gl, 0, v, n, pair.main_pose(0, i), insets[i])
            tiles.append(scene.render_inset(gl, 0, tile)[..., :3].copy())
    label_h = max(18, tile // 7)
    sheet = Image.new("RGB", (tile * t, tile + label_h), (250, 250, 250))
    draw = ImageDraw.Draw(sheet)
    font = ImageFont.load_default(size=int(label_h * 0.7))
    for k, (name, img) in enumerate(zip(names, tiles, strict=False)):
        sheet.paste(Image.fromarray(img), (k * tile, 0))
        draw.text((k * tile + tile / 2, tile + label_h / 2), name, fill=(20, 20, 20), font=font, anchor="mm")
    return write_png(np.asarray(sheet), out_png)


#: joints under which the contact shadow blobs go
_SHADOW_JOINTS = ("pelvis", "left_foot", "right_foot")


def _relaxed_arms(n_frames: int) -> np.ndarray:
    """``(T, 21, 3)`` body pose with the arms lowered from the rest T-pose."""
    pose = np.zeros((n_frames, 21, 3), dtype=np.float32)
    pose[:, SMPLX_JOINT_NAMES.index("left_shoulder") - 1, 2] = -1.2
    pose[:, SMPLX_JOINT_NAMES.index("right_shoulder") - 1, 2] = 1.2
    return pose
