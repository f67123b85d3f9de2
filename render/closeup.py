"""The face close-up camera: in front of the face, from the head joint's own orientation.

The camera sits ``distance`` metres along the head's forward axis (its rotation's third column,
+z at rest for the mannequin, the SMPL-X mesh and characters alike), looking back at the face
centre with the head's up axis, so the inset shows the face frontally whatever the head does
(turns, tilts, a bow or a sit-down). The head's axes are smoothed over time with a Gaussian of
``RenderConfig.inset_smooth_frames`` frames (zero phase: the whole clip is known) so capture
jitter does not shake the view; the centre is not smoothed, so the face stays centred.
``RenderConfig.inset_follow = "body"`` keeps the earlier camera along the body's heading.

The close-up frames the head alone: the camera aims at the middle of the head's vertices (the
motion's ``head_mask``) along the head's up axis, at the distance where the head's height is
``RenderConfig.inset_head_fraction`` of the inset's (70 %), and the scene shows that camera the
head-only copy of the mesh (``render.scene.StageScene``), so hands and arms never cross the face.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

from render.config import RenderConfig

#: a head turn faster than this between two frames (degrees) is a jump, not jitter: no smoothing across it
JUMP_DEG = 12.0


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def head_track_poses(centers: np.ndarray, rotations: np.ndarray, distance: float, smooth_frames: float) -> np.ndarray:
    """``(T, 4, 4)`` camera poses (OpenGL: looking down -z) for face ``centers (T, 3)`` and head
    ``rotations (T, 3, 3)``."""
    fwd, up = rotations[:, :, 2].astype(np.float64), rotations[:, :, 1].astype(np.float64)
    if smooth_frames > 0 and len(fwd) > 1:
        # smooth within runs between jumps (a cut, the step condition's once-a-second jump) and held
        # poses (the step condition holds a pose exactly for a second, whatever the size of its jump), and
        # leave a run that does not move exactly as it is (held poses keep identical pixels)
        step = np.degrees(np.arccos(np.clip((fwd[1:] * fwd[:-1]).sum(-1), -1.0, 1.0)))
        held = np.all(rotations[1:] == rotations[:-1], axis=(1, 2))  # an exactly held pose (the step condition)
        beside = held.copy()  # ... and the change between two holds, however small
        beside[1:] |= held[:-1]
        beside[:-1] |= held[1:]
        cuts = [0, *(np.flatnonzero((step > JUMP_DEG) | beside) + 1).tolist(), len(fwd)]
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            for v in (fwd, up):
                if b - a > 1 and np.ptp(v[a:b], axis=0).max() > 0:
                    v[a:b] = gaussian_filter1d(v[a:b], smooth_frames, axis=0, mode="nearest")
    back = _unit(fwd)
    right = _unit(np.cross(up, back))
    true_up = np.cross(back, right)
    pose = np.tile(np.eye(4), (len(back), 1, 1))
    pose[:, :3, 0], pose[:, :3, 1], pose[:, :3, 2] = right, true_up, back
    pose[:, :3, 3] = centers + distance * back
    return pose


def body_heading_poses(centers: np.ndarray, root_rotations: np.ndarray, distance: float) -> np.ndarray:
    """``(T, 4, 4)`` the earlier close-up: in front of the head along the body's heading."""
    fwd = root_rotations[:, :, 2].copy()
    fwd[:, 1] = 0.0
    norm = np.linalg.norm(fwd, axis=1, keepdims=True)
    fwd = np.where(norm > 1e-6, fwd / np.maximum(norm, 1e-6), np.array([0.0, 0.0, 1.0]))
    rot = np.zeros((len(fwd), 3, 3))
    rot[:, :, 2], rot[:, 1, 1] = fwd, 1.0
    centers = np.asarray(centers, np.float64)
    return head_track_poses(centers, rot, distance, 0.0) + _lift(len(fwd))


def _lift(n: int) -> np.ndarray:
    out = np.zeros((n, 4, 4))
    out[:, 1, 3] = 0.01
    return out


def head_rotations(motion) -> np.ndarray:
    """``(T, 3, 3)`` world head rotations of any side motion (avatar, SMPL-X mesh, character)."""
    if hasattr(motion, "head_rotations"):
        return motion.head_rotations()
    return motion.rotations[:, motion.skeleton.names.index("head")]


def head_extent(motion) -> tuple[float, float] | None:
    """``(height, middle)`` of the head's vertices (``motion.head_mask``, or ``head_fit_mask``
    where a character has one: the head less its hair parts) along the head's up axis at frame 0,
    metres, ``middle`` measured from ``motion.head_center(0)``; ``None`` without a mask."""
    mask = getattr(motion, "head_mask", None)
    fit = getattr(motion, "head_fit_mask", None)  # the head without its hair (a character's)
    if mask is not None and fit is not None and np.any(fit):
        mask = fit
    if mask is None or not np.any(mask):
        return None
    v, _ = motion.frame(0)
    up = head_rotations(motion)[0][:, 1]
    h = (np.asarray(v, np.float64)[np.asarray(mask, bool)] - motion.head_center(0)) @ up
    return float(np.ptp(h)), float(h.max() + h.min()) / 2


def inset_distance(height: float, config: RenderConfig) -> float:
    """Camera distance at which a head ``height`` metres tall fills ``inset_head_fraction`` of the inset."""
    return height / config.inset_head_fraction / (2 * np.tan(np.radians(config.inset_yfov_deg) / 2))


def inset_poses(motion, config: RenderConfig) -> np.ndarray:
    """``(T, 4, 4)`` close-up camera of every frame of ``motion`` (see the module docstring)."""
    centers = np.stack([motion.head_center(i) for i in range(motion.n_frames)])
    distance = config.inset_distance * float(getattr(motion, "inset_scale", 1.0))
    extent = head_extent(motion) if config.inset_head_fraction > 0 else None
    if extent is not None:
        height, middle = extent
        distance = inset_distance(height, config)
        centers = centers + middle * head_rotations(motion)[:, :, 1]
    if config.inset_follow == "body":
        return body_heading_poses(centers, motion.rotations[:, 0], distance)
    return head_track_poses(centers, head_rotations(motion), distance, config.inset_smooth_frames)
