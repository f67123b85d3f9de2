"""AMASS ``.npz`` (SMPL-H or SMPL-X poses, z up) -> Motion-X body motion (y up, 30 fps).

Keys read: ``poses (T, 156)`` (SMPL-H: root 3, body 63, hands 90) or ``(T, 165)`` (SMPL-X: root
3, body 63, jaw 3, eyes 6, hands 90), ``trans (T, 3)`` metres, ``mocap_frame_rate`` or
``mocap_framerate``, optionally ``betas`` and ``gender``. The jaw and eyes are dropped (B2F owns the
face); the hands are kept; ``betas`` are kept only for SMPL-X poses (SMPL-H shape coefficients
mean something else in SMPL-X) and cut to Motion-X's 10.
"""

from __future__ import annotations

import logging
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from b2f.mocap.axes import UP_ROTATIONS
from b2f.mocap.resample import lerp, output_times, same_rate, slerp
from b2f.motion.skeleton import Skeleton, default_skeleton

logger = logging.getLogger(__name__)

AMASS_KEYS = ("poses", "trans")
_FPS_KEYS = ("mocap_frame_rate", "mocap_framerate")
#: pose width -> (model, slice of the 90 hand columns)
_LAYOUTS = {156: ("SMPL-H", slice(66, 156)), 165: ("SMPL-X", slice(75, 165))}


@dataclass
class AmassMotion:
    """An AMASS sequence converted to Motion-X axes and rate.

    Attributes
    ----------
    root_orient (N, 3), pose_body (N, 63), pose_hand (N, 90), trans (N, 3), betas (10,) : fields.
    model : ``"SMPL-H"`` or ``"SMPL-X"``. gender : as stored. src_fps : the source rate.
    src_frames : source frame count. up : the source's up axis.
    """

    root_orient: np.ndarray
    pose_body: np.ndarray
    pose_hand: np.ndarray
    trans: np.ndarray
    betas: np.ndarray
    model: str
    gender: str
    src_fps: float
    src_frames: int
    up: str


def is_amass(keys) -> bool:
    """Whether an ``.npz``'s keys look like AMASS (``poses`` and ``trans``)."""
    return all(k in keys for k in AMASS_KEYS)


def _load(path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise ValueError(f"{path}: unreadable .npz ({type(exc).__name__}: {exc})") from None


def _checked_arrays(path: Path) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, float]:
    """``(data, poses, trans, source fps)`` of an AMASS file, every array checked."""
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such AMASS file")
    data = _load(path)
    missing = [k for k in AMASS_KEYS if k not in data]
    if missing:
        raise ValueError(f"{path}: not an AMASS .npz (no {', '.join(missing)})")
    poses, trans = np.asarray(data["poses"], np.float64), np.asarray(data["trans"], np.float64)
    if poses.ndim != 2 or poses.shape[1] not in _LAYOUTS:
        raise ValueError(f"{path}: 'poses' must be (T, 156) SMPL-H or (T, 165) SMPL-X, got {poses.shape}")
    n = poses.shape[0]
    if n == 0:
        raise ValueError(f"{path}: 'poses' has no frames")
    if trans.shape != (n, 3):
        raise ValueError(f"{path}: 'trans' must be ({n}, 3), got {trans.shape}")
    for key, arr in (("poses", poses), ("trans", trans)):
        bad = ~np.isfinite(arr)
        if bad.any():
            raise ValueError(f"{path}: {key!r} contains NaN/inf (first at frame {int(np.argwhere(bad)[0][0])})")
    fps_key = next((k for k in _FPS_KEYS if k in data), None)
    if fps_key is None:
        raise ValueError(f"{path}: no frame rate (key mocap_frame_rate or mocap_framerate)")
    src_fps = float(np.asarray(data[fps_key]).item())
    if not (np.isfinite(src_fps) and src_fps > 0):
        raise ValueError(f"{path}: {fps_key} = {src_fps} is not a positive frame rate")
    return data, poses, trans, src_fps


def _up_axis(path: Path, root_r: np.ndarray, up: str) -> str:
    """``up``, or with ``"auto"`` the body's own up axis (median over frames of the root's +y)."""
    if up == "auto":
        v = np.median(root_r[:, :, 1], axis=0)  # the body's +y in world
        axis = int(np.argmax(np.abs(v)))
        if v[axis] <= 0 or axis == 0:
            raise ValueError(f"{path}: the body points along {'-' if v[axis] < 0 else '+'}{'xyz'[axis]}; pass --up y|z")
        return "y" if axis == 1 else "z"
    if up not in UP_ROTATIONS:
        raise ValueError(f"unknown --up {up!r}: use auto, y or z")
    return up


def read_amass(
    path: str | Path,
    fps: float = 30.0,
    up: str = "auto",
    start: float | None = None,
    end: float | None = None,
    skeleton: Skeleton | None = None,
) -> AmassMotion:
    """Read and convert an AMASS ``.npz`` (see the module docstring).

    ``up="auto"`` reads the up axis from the root orientation (the body's own up, median over
    frames); AMASS itself is z up. ``start``/``end`` cut the source in seconds.
    """
    path = Path(path)
    data, poses, trans, src_fps = _checked_arrays(path)
    n = poses.shape[0]
    model, hands = _LAYOUTS[poses.shape[1]]
    betas = np.zeros(10)
    if model == "SMPL-X" and "betas" in data:
        b = np.asarray(data["betas"], np.float64).reshape(-1)[:10]
        betas[: b.size] = b
    elif "betas" in data:
        logger.info("%s: SMPL-H betas not carried over to SMPL-X (shape set to zero)", path)
    gender = str(np.asarray(data["gender"]).item()) if "gender" in data else "neutral"

    aa = np.concatenate([poses[:, :66], poses[:, hands]], axis=1).reshape(n, -1, 3)  # (T, 52, 3)
    root_r = Rotation.from_rotvec(aa[:, 0]).as_matrix()  # (T, 3, 3)
    up = _up_axis(path, root_r, up)
    u = UP_ROTATIONS[up]
    skeleton = default_skeleton() if skeleton is None else skeleton
    j0 = skeleton.rest_joints[0]
    # world' = U world: root rotation U R, and the root joint J0 + trans -> U (J0 + trans)
    aa[:, 0] = Rotation.from_matrix(u @ root_r).as_rotvec()
    trans = (j0 + trans) @ u.T - j0

    if not same_rate(src_fps, fps) or start is not None or end is not None:
        times = output_times(n, src_fps, fps, start, end)
        q = slerp(Rotation.from_rotvec(aa.reshape(-1, 3)).as_quat().reshape(n, -1, 4), times, src_fps)
        aa = Rotation.from_quat(q.reshape(-1, 4)).as_rotvec().reshape(len(times), -1, 3)
        trans = lerp(trans, times, src_fps)
    m = aa.shape[0]
    logger.info("%s: AMASS %s, %d frames at %g fps -> %d frames at %g fps, up %s", path, model, n, src_fps, m, fps, up)
    return AmassMotion(
        root_orient=aa[:, 0], pose_body=aa[:, 1:22].reshape(m, 63), pose_hand=aa[:, 22:].reshape(m, 90),
        trans=trans, betas=betas, model=model, gender=gender, src_fps=src_fps, src_frames=n, up=up,
    )  # fmt: skip
