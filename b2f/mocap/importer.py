"""``import_motion``: a BVH or AMASS file -> a Motion-X clip (30 fps, SMPL-X body, y up, metres).

The clip has SMPL-X body rotations, root orientation and translation; hands at rest (AMASS: the
source's hands); jaw, expression and face shape zero (B2F fills the face) -- except for a paired
body + face capture (BEAT2, SMPL-X files with expressions), whose jaw and first 50 expression
coefficients fill ``pose_jaw`` / ``face_expr`` and whose whole face rides in ``clip.capture``
(saved as the ``<stem>.capture.npz`` side-car, :mod:`b2f.motion.captured_face`).
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from b2f.mocap.amass import read_amass
from b2f.mocap.axes import detect_units, path_length, up_rotation
from b2f.mocap.bvh_reader import BvhMotion, read_bvh
from b2f.mocap.calibration import leading_calibration
from b2f.mocap.checks import HEAD_YAW_WARN_DEG, median_head_yaw_deg
from b2f.mocap.conventions import JointMap, resolve_joint_map
from b2f.mocap.resample import output_times, same_rate
from b2f.mocap.retarget import retarget, smplx_leg_length
from b2f.mocap.source import SourceMotion, from_bvh, rest_frame_first
from b2f.motion.captured_face import CapturedFace
from b2f.motion.motionx import FPS, LAYOUT, MotionXClip, save_clip
from b2f.motion.skeleton import BODY_JOINT_NAMES

logger = logging.getLogger(__name__)

SOURCE_SUFFIXES = (".bvh", ".npz")


@dataclass
class ImportInfo:
    """What an import found and did (logged; recorded in the cache's sidecar JSON)."""

    source: str
    kind: str  # "bvh" or "amass"
    convention: str = ""
    units: str = "m"  # a name of b2f.mocap.axes.UNITS, or "legs" (scaled to SMPL-X's leg length)
    units_m: float = 1.0
    up: str = "y"
    src_fps: float = FPS
    src_frames: int = 0
    frames: int = 0
    dropped_rest_frame: bool = False
    dropped_frames: int = 0  # leading calibration / rest frames dropped (b2f.mocap.calibration)
    root_scale: float = 1.0
    head_yaw_deg: float = 0.0  # median |head yaw from the pelvis| of the imported clip (b2f.mocap.checks)
    unmapped: list[str] = field(default_factory=list)
    face: str = ""  # the captured face imported with the body ("" = none), e.g. "100 expressions, jaw, eyes"

    def to_dict(self) -> dict:
        return asdict(self)


def _clip(root_orient, pose_body, trans, path: Path, pose_hand=None, betas=None,
          face: CapturedFace | None = None) -> MotionXClip:
    n = root_orient.shape[0]
    widths = dict(LAYOUT)
    fields = {name: np.zeros((n, w), np.float32) for name, w in LAYOUT}
    fields["root_orient"] = np.asarray(root_orient, np.float32)
    fields["pose_body"] = np.asarray(pose_body, np.float32).reshape(n, widths["pose_body"])
    fields["trans"] = np.asarray(trans, np.float32)
    if pose_hand is not None:
        fields["pose_hand"] = np.asarray(pose_hand, np.float32)
    if betas is not None:
        fields["betas"] = np.broadcast_to(np.asarray(betas, np.float32), (n, widths["betas"])).copy()
    if face is not None:
        fields["pose_jaw"] = face.jaw.copy()
        fields["face_expr"] = face.expressions[:, : widths["face_expr"]].copy()
    clip = MotionXClip(**fields, name=path.stem, path=path, fps=FPS, capture=face)
    bad = ~np.isfinite(clip.to_array())
    if bad.any():  # internal invariant: a finite source gives a finite clip
        raise ValueError(f"{path}: import produced NaN/inf (frame {int(np.argwhere(bad)[0][0])})")
    return clip


def import_bvh(
    path: Path,
    skeleton: str = "auto",
    fps: float = FPS,
    units: str = "auto",
    up: str = "auto",
    start: float | None = None,
    end: float | None = None,
    drop_rest_frame: bool = True,
) -> tuple[MotionXClip, ImportInfo]:
    """BVH -> Motion-X clip (see :func:`import_motion`)."""
    where = str(path)
    motion = read_bvh(path)
    jm = resolve_joint_map(motion.names, skeleton, where)
    info = ImportInfo(source=where, kind="bvh", convention=jm.convention, src_fps=motion.fps,
                      src_frames=len(motion.frames), unmapped=jm.unmapped())
    src = from_bvh(motion)
    names = {n: k for k, n in enumerate(BODY_JOINT_NAMES)}
    s = {n: jm.source[k] for n, k in names.items()}
    height = path_length(src.rest_local, src.parents, s["left_ankle"], s["head"])
    if drop_rest_frame:
        src = _drop_leading_rest(src, motion, jm, height, info)
    if not same_rate(src.fps, fps) or start is not None or end is not None:
        src = src.resampled(output_times(src.n_frames, src.fps, fps, start, end), fps)
    rot, pos = src.world()  # (N, J, 3, 3), (N, J, 3) source units and axes
    rest = src.rest_positions()
    legs = [path_length(src.rest_local, src.parents, s[f"{side}_hip"], s[f"{side}_ankle"]) for side in ("left", "right")]
    info.units, info.units_m = detect_units(height, units, where, float(np.mean(legs)), smplx_leg_length())
    up_vec = pos[:, s["head"]] - 0.5 * (pos[:, s["left_ankle"]] + pos[:, s["right_ankle"]])
    info.up, u = up_rotation(up_vec, up, where)
    rel = u @ rot @ u.T  # rotation relative to the (identity) rest, in y-up axes
    ends = np.array([j.end_site if j.end_site is not None else np.full(3, np.nan) for j in motion.joints])
    res = retarget(rel, info.units_m * pos @ u.T, info.units_m * rest @ u.T, jm, info.units_m * height,
                   end_sites=info.units_m * ends @ u.T)
    info.root_scale, info.frames = res.root_scale, res.trans.shape[0]
    clip = _clip(res.root_orient, res.body_pose, res.trans, path)
    info.head_yaw_deg = round(median_head_yaw_deg(clip), 2)
    logger.info(
        "%s: %s skeleton, %d frames at %.4g fps -> %d at %g fps, units %s (%g m), up %s, root scaled x%.3f, "
        "median head yaw from the pelvis %.1f deg",
        where, jm.convention, info.src_frames, info.src_fps, info.frames, fps, info.units, info.units_m, info.up,
        res.root_scale, info.head_yaw_deg,
    )
    if info.head_yaw_deg > HEAD_YAW_WARN_DEG:
        logger.warning("%s: the imported head looks %.0f deg away from the pelvis's heading (median); if the actor "
                       "looks ahead, the skeleton's mapping is wrong (pass --skeleton or a MAP.toml)", where,
                       info.head_yaw_deg)
    return clip, info


def _drop_leading_rest(src: SourceMotion, motion: BvhMotion, jm: JointMap, height: float,
                       info: ImportInfo) -> SourceMotion:
    """``src`` without its leading calibration T-/A-pose frames (:mod:`b2f.mocap.calibration`) or
    its leading all-zero rest frame; one log line says what was dropped."""
    found = leading_calibration(src.world()[1], jm, height)
    if found.frames:
        what = (f"frame 0 is a calibration {found.pose}" if found.frames == 1 else
                f"frames 0-{found.frames - 1} are a calibration {found.pose}")
        why = f"arms straight, {found.arm_raise_deg:.0f} deg from hanging down, legs straight"
    elif rest_frame_first(motion):
        found.frames, what, why = 1, "frame 0 is a rest pose", "all joint rotations zero"
    else:
        return src
    logger.info("%s: %s (%s); dropped (--keep-first-frame keeps it)", info.source, what, why)
    info.dropped_rest_frame, info.dropped_frames = True, found.frames
    return src.take(np.arange(found.frames, src.n_frames))


def import_amass(path: Path, fps: float = FPS, up: str = "auto", start: float | None = None,
                 end: float | None = None) -> tuple[MotionXClip, ImportInfo]:
    """AMASS ``.npz`` -> Motion-X clip (see :mod:`b2f.mocap.amass`)."""
    a = read_amass(path, fps=fps, up=up, start=start, end=end)
    info = ImportInfo(source=str(path), kind="amass", convention=a.model, up=a.up, src_fps=a.src_fps,
                      src_frames=a.src_frames, frames=a.root_orient.shape[0])
    if a.face is not None:
        info.face = f"{a.face.n_expressions} expressions, jaw" + (", eyes" if a.face.has_eyes else "")
        logger.info("%s: captured face imported (%s)", path, info.face)
    return _clip(a.root_orient, a.pose_body, a.trans, path, a.pose_hand, a.betas, a.face), info


def import_motion_info(
    src: str | Path,
    skeleton: str = "auto",
    fps: float = FPS,
    units: str = "auto",
    up: str = "auto",
    start: float | None = None,
    end: float | None = None,
    drop_rest_frame: bool = True,
) -> tuple[MotionXClip, ImportInfo]:
    """:func:`import_motion` that also returns what it found (:class:`ImportInfo`)."""
    path = Path(src)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such motion file")
    if fps != FPS:
        logger.warning("%s: importing at %g fps; Motion-X and B2F expect %g fps", path, fps, FPS)
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        return import_bvh(path, skeleton, fps, units, up, start, end, drop_rest_frame)
    if suffix == ".npz":
        return import_amass(path, fps, up, start, end)
    raise ValueError(f"{path}: motion file must be .bvh or AMASS .npz, got {suffix or 'no suffix'!r}")


def import_motion(
    src: str | Path,
    skeleton: str = "auto",
    fps: float = FPS,
    units: str = "auto",
    up: str = "auto",
    start: float | None = None,
    end: float | None = None,
    drop_rest_frame: bool = True,
) -> MotionXClip:
    """Import a BVH or AMASS ``.npz`` as a Motion-X clip.

    Parameters
    ----------
    src : ``.bvh`` or AMASS ``.npz``.
    skeleton : BVH joint names: ``auto``, ``cmu``, ``bandai``, ``mixamo``, ``secondlife``, ``smplx``
        or a mapping ``.toml`` (see :mod:`b2f.mocap.conventions`).
    fps : output frame rate (Motion-X: 30).
    units : BVH units ``auto``, ``m``, ``cm`` or ``inch``.
    up : up axis ``auto``, ``y`` or ``z``.
    start, end : seconds of the source to keep (from its first frame of motion).
    drop_rest_frame : drop a BVH's leading calibration T-/A-pose frames (found by the pose,
        :mod:`b2f.mocap.calibration`) or all-zero rest frame (logged); ``--keep-first-frame``
        turns it off.

    Returns
    -------
    MotionXClip with ``T`` frames at ``fps``: ``root_orient (T, 3)``, ``pose_body (T, 63)``,
    ``trans (T, 3)`` metres, y up; hands at rest (AMASS: the source's); face zero, or a paired
    capture's face (``pose_jaw``, ``face_expr`` = its first 50 coefficients, ``capture`` = all of
    it); ``path`` = ``src``.

    Raises
    ------
    FileNotFoundError : ``src`` does not exist.
    ValueError : one line naming the file and the line or joint (not BVH, truncated MOTION block,
        a frame with the wrong number of values, NaN, unmapped required joints, ...).
    """
    return import_motion_info(src, skeleton, fps, units, up, start, end, drop_rest_frame)[0]


def write_motion_clip(clip: MotionXClip, out: str | Path) -> Path:
    """Write ``clip`` atomically as ``.npy`` ``(T, 322)`` float32 (or ``.npz`` named keys)."""
    return save_clip(clip, out)
