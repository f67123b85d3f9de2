"""AMASS-layout ``.npz`` (SMPL-H or SMPL-X poses; AMASS, BEAT2) -> Motion-X motion (y up, 30 fps).

Keys read: ``poses (T, 156)`` (SMPL-H: root 3, body 63, hands 90) or ``(T, 165)`` (SMPL-X: root
3, body 63, jaw 3, eyes 6, hands 90), ``trans (T, 3)`` metres, ``mocap_frame_rate`` or
``mocap_framerate``, optionally ``betas`` and ``gender``. The hands are kept; ``betas`` are kept
only for SMPL-X poses (SMPL-H shape coefficients mean something else in SMPL-X) and cut to
Motion-X's 10.

**The face** (:func:`read_face`): a SMPL-X file's jaw (joint 22, ``poses[:, 66:69]``) and eyes
(joints 23-24) and its FLAME expression coefficients (``expressions (T, E)``, BEAT2's
``smplxflame_30`` key, or ``expression``, the SMPL-X model's / SHOW's; ``jaw_pose (T, 3)``
overrides the joint) are imported too. A SMPL-X parameter file (``global_orient``,
``body_pose``, ``transl``, optional ``left_hand_pose``/``right_hand_pose`` (45 each),
``jaw_pose``, ``leye_pose``, ``reye_pose``, ``expression``, ``betas``) is read as the same
SMPL-X layout (:func:`smplx_params_to_poses`).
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
from b2f.motion.captured_face import MIN_EXPRESSIONS, CapturedFace
from b2f.motion.skeleton import Skeleton, default_skeleton

logger = logging.getLogger(__name__)

AMASS_KEYS = ("poses", "trans")
#: a SMPL-X parameter file (the model's forward() arguments, as SHOW / TalkSHOW-style fits save them)
SMPLX_PARAM_KEYS = ("global_orient", "body_pose", "transl")
_EXPRESSION_KEYS = ("expressions", "expression")
_FPS_KEYS = ("mocap_frame_rate", "mocap_framerate", "fps")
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
    face: CapturedFace | None = None


def is_amass(keys) -> bool:
    """Whether an ``.npz``'s keys look like AMASS (``poses`` and ``trans``) or a SMPL-X parameter
    file (``global_orient``, ``body_pose``, ``transl``)."""
    return all(k in keys for k in AMASS_KEYS) or all(k in keys for k in SMPLX_PARAM_KEYS)


def smplx_params_to_poses(path: Path, data: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """A SMPL-X parameter file's arrays as the AMASS SMPL-X layout (``poses (T, 165)``, ``trans``).

    Missing hands, jaw and eyes are zero; PCA hand poses (not 45 wide) are refused.
    """
    go = np.asarray(data["global_orient"], np.float64).reshape(len(data["global_orient"]), -1)
    n = go.shape[0]
    parts = {"global_orient": 3, "body_pose": 63, "jaw_pose": 3, "leye_pose": 3, "reye_pose": 3,
             "left_hand_pose": 45, "right_hand_pose": 45}
    cols = []
    for key, width in parts.items():
        if key not in data:
            cols.append(np.zeros((n, width)))
            continue
        arr = np.asarray(data[key], np.float64).reshape(np.asarray(data[key]).shape[0], -1)
        if arr.shape != (n, width):
            pca = " (PCA hand poses are not supported: save full 45-value hand poses)" if "hand" in key else ""
            raise ValueError(f"{path}: {key!r} must be ({n}, {width}), got {arr.shape}{pca}")
        cols.append(arr)
    out = dict(data)
    out["poses"] = np.concatenate(cols, axis=1)  # (T, 165) root, body, jaw, eyes, hands
    out["trans"] = np.asarray(data["transl"], np.float64).reshape(n, 3)
    return out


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
    if "poses" not in data and all(k in data for k in SMPLX_PARAM_KEYS):
        data = smplx_params_to_poses(path, data)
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
        raise ValueError(f"{path}: no frame rate (key mocap_frame_rate, mocap_framerate or fps)")
    src_fps = float(np.asarray(data[fps_key]).item())
    if not (np.isfinite(src_fps) and src_fps > 0):
        raise ValueError(f"{path}: {fps_key} = {src_fps} is not a positive frame rate")
    return data, poses, trans, src_fps


def read_face(path: Path, data: dict[str, np.ndarray], poses: np.ndarray) -> CapturedFace | None:
    """The captured face of an AMASS-layout file's arrays, at the source rate (None: no face).

    The jaw is ``jaw_pose`` if present, else SMPL-X joint 22 (``poses[:, 66:69]``); the eyes are
    joints 23-24; the expressions ``expressions`` or ``expression`` ``(T, E >= 50)``. A SMPL-H file
    without expression keys has no face. Raises ``ValueError`` for a face of the wrong width or
    length, or NaN/inf; warns when the file has a face whose every value is zero.
    """
    n = poses.shape[0]
    smplx = poses.shape[1] == 165
    key = next((k for k in _EXPRESSION_KEYS if k in data), None)
    if not smplx and key is None and "jaw_pose" not in data:
        return None
    if key is not None:
        expr = np.asarray(data[key], np.float64)
        if expr.ndim != 2 or expr.shape[0] != n or expr.shape[1] < MIN_EXPRESSIONS:
            raise ValueError(f"{path}: {key!r} must be ({n}, E >= {MIN_EXPRESSIONS}) FLAME expression "
                             f"coefficients, got {expr.shape}")
    else:
        expr = np.zeros((n, MIN_EXPRESSIONS))
    if "jaw_pose" in data:
        jaw = np.asarray(data["jaw_pose"], np.float64)
        if jaw.shape != (n, 3):
            raise ValueError(f"{path}: 'jaw_pose' must be ({n}, 3), got {jaw.shape}")
    else:
        jaw = poses[:, 66:69] if smplx else np.zeros((n, 3))
    eyes = poses[:, 69:75] if smplx else np.zeros((n, 6))
    for name, arr in ((key or "expressions", expr), ("jaw", jaw)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{path}: {name!r} contains NaN/inf (first at frame "
                             f"{int(np.argwhere(~np.isfinite(arr))[0][0])})")
    face = CapturedFace(expr, jaw, eyes, has_eyes=smplx, source=f"{path.name} ({'beat2' if key == 'expressions' else 'smplx'})")
    if face.is_still():
        logger.warning("%s: the file has a body but an all-zero face (jaw%s); imported without a face", path,
                       f" and {key!r}" if key else ", no expression key")
        return None
    return face


def _resample_face(face: CapturedFace, times: np.ndarray, src_fps: float) -> CapturedFace:
    """The face at ``times`` (seconds): linear for expressions, SLERP for the jaw and eyes."""
    n = face.n_frames
    rot = np.concatenate([face.jaw, face.eyes], axis=1).reshape(n, 3, 3)  # (T, 3 joints, 3)
    q = slerp(Rotation.from_rotvec(rot.reshape(-1, 3)).as_quat().reshape(n, 3, 4), times, src_fps)
    rot = Rotation.from_quat(q.reshape(-1, 4)).as_rotvec().reshape(len(times), 9)
    return CapturedFace(lerp(face.expressions, times, src_fps), rot[:, :3], rot[:, 3:], face.has_eyes, face.source)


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
    face = read_face(path, data, poses)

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
        face = None if face is None else _resample_face(face, times, src_fps)
    m = aa.shape[0]
    logger.info("%s: AMASS %s, %d frames at %g fps -> %d frames at %g fps, up %s", path, model, n, src_fps, m, fps, up)
    return AmassMotion(
        root_orient=aa[:, 0], pose_body=aa[:, 1:22].reshape(m, 63), pose_hand=aa[:, 22:].reshape(m, 90),
        trans=trans, betas=betas, model=model, gender=gender, src_fps=src_fps, src_frames=n, up=up, face=face,
    )  # fmt: skip
