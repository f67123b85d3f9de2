"""More bodies from the captured ones: left/right mirrored and time-rescaled copies of a clip.

Used by the real-body world (:func:`b2f.synth.bodies.generate_body_world`, ``b2f synth --bodies
--augment mirror,speed``) on its *training* clips only; the augmented body gets its own face from
the same cause detectors, so the truth stays consistent with the body.

Mirror (:func:`mirror_clip`). The SMPL-X rest frame has the character's left on +x, so the
body's own mirror is ``Mx = diag(-1, 1, 1)`` in that frame: every local rotation ``R`` (body,
hands, jaw) becomes ``Mx R Mx`` (axis-angle ``(x, y, z) -> (x, -y, -z)``) and moves to the joint's
left/right twin. The root is mirrored across the body's sagittal plane in the world: the vertical
plane through the pelvis of the first frame whose normal is the pelvis's horizontal left
direction there (``Mw = I - 2 n n^T``); the root rotation becomes ``Mw G Mx`` and the pelvis
position ``Mw (p - c) + c``. On a left/right-symmetric rest skeleton the forward kinematics of
the mirrored clip are exactly the mirrored joints with left and right swapped; mirroring twice
gives the original.

Speed (:func:`speed_clip`): a copy played ``speed`` times as fast, resampled at 30 fps
(quaternion SLERP for rotations, linear for the translation; :mod:`b2f.mocap.resample`).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from b2f.mocap.resample import lerp, slerp
from b2f.motion.motionx import MotionXClip
from b2f.motion.skeleton import BODY_JOINT_NAMES, Skeleton, default_skeleton

#: the augmentations ``--augment`` accepts
AUGMENTATIONS = ("mirror", "speed")
#: the speed factors of ``speed`` (one copy each)
SPEEDS = (0.8, 1.25)
#: every copy's label, in a fixed order (a world gives copy ``k`` of clip ``i`` of ``n`` the
#: index ``(k + 1) * n + i``, so its face streams do not depend on which augmentations are on)
COPY_LABELS = ("mirror",) + tuple(f"speed{s:g}" for s in SPEEDS)
#: axis-angle sign flip of a rotation mirrored across the body's sagittal plane (x = 0)
_FLIP = np.array([1.0, -1.0, -1.0])
_MX = np.diag([-1.0, 1.0, 1.0])
N_HAND_JOINTS = 15


def parse_augment(text: str | None) -> tuple[str, ...]:
    """``"mirror,speed"`` -> ``("mirror", "speed")``; ``ValueError`` for an unknown name."""
    names = tuple(x.strip() for x in (text or "").split(",") if x.strip())
    bad = [n for n in names if n not in AUGMENTATIONS]
    if bad:
        raise ValueError(f"--augment: unknown augmentation {bad[0]!r}; choose from {', '.join(AUGMENTATIONS)}")
    return tuple(dict.fromkeys(names))


def mirror_permutation(names: tuple[str, ...] = BODY_JOINT_NAMES) -> np.ndarray:
    """Index of each joint's left/right twin (itself for the spine, neck and head)."""
    def twin(n: str) -> str:
        if n.startswith("left_"):
            return "right_" + n[5:]
        if n.startswith("right_"):
            return "left_" + n[6:]
        return n
    return np.array([names.index(twin(n)) for n in names])


def _mirror_local(aa: np.ndarray, perm: np.ndarray | None = None) -> np.ndarray:
    """Local axis-angles ``(T, J, 3)`` mirrored (and moved to their twins when ``perm`` is given)."""
    out = aa * _FLIP
    return out[:, perm] if perm is not None else out


def _sagittal_normal(root_orient0: np.ndarray) -> np.ndarray:
    """Unit horizontal (y = 0) left direction of the pelvis at the first frame."""
    left = Rotation.from_rotvec(root_orient0).as_matrix() @ np.array([1.0, 0.0, 0.0])
    left[1] = 0.0
    norm = np.linalg.norm(left)
    return left / norm if norm > 1e-6 else np.array([1.0, 0.0, 0.0])


def mirror_clip(clip: MotionXClip, skeleton: Skeleton | None = None) -> MotionXClip:
    """The clip mirrored left/right across the body's sagittal plane (module doc); the face fields
    are copied unchanged (a world re-authors them from the mirrored body)."""
    sk = default_skeleton() if skeleton is None else skeleton
    rest_root = sk.rest_joints[0]
    t = clip.n_frames
    root = clip.root_orient.astype(np.float64)
    n = _sagittal_normal(root[0])
    mw = np.eye(3) - 2.0 * np.outer(n, n)
    g = Rotation.from_rotvec(root).as_matrix()
    root_m = Rotation.from_matrix(mw @ g @ _MX).as_rotvec()
    body = np.concatenate([np.zeros((t, 1, 3)), clip.body_pose.astype(np.float64)], axis=1)
    body_m = _mirror_local(body, mirror_permutation())[:, 1:]
    hands = clip.pose_hand.astype(np.float64).reshape(t, 2, N_HAND_JOINTS, 3)[:, ::-1]
    pelvis = clip.trans.astype(np.float64) + rest_root
    c = pelvis[0]
    trans_m = (pelvis - c) @ mw.T + c - rest_root
    f32 = np.float32
    return MotionXClip(
        root_orient=root_m.astype(f32), pose_body=body_m.reshape(t, -1).astype(f32),
        pose_hand=_mirror_local(hands.reshape(t, -1, 3)).reshape(t, -1).astype(f32),
        pose_jaw=(clip.pose_jaw * _FLIP).astype(f32), face_expr=clip.face_expr.copy(),
        face_shape=clip.face_shape.copy(), trans=trans_m.astype(f32), betas=clip.betas.copy(),
        name=f"{clip.name}_mirror", path=clip.path, fps=clip.fps,
    )  # fmt: skip


def speed_frames(n_frames: int, speed: float) -> int:
    """Frames of a copy of an ``n_frames`` clip played ``speed`` times as fast."""
    return int(np.floor((n_frames - 1) / speed + 1e-6)) + 1


def speed_clip(clip: MotionXClip, speed: float) -> MotionXClip:
    """The clip played ``speed`` times as fast (> 1 faster and shorter), resampled at the clip's fps."""
    if speed <= 0:
        raise ValueError(f"speed must be positive, got {speed}")
    t = clip.n_frames
    times = np.arange(speed_frames(t, speed)) * speed / clip.fps
    aa = np.concatenate([clip.root_orient[:, None], clip.body_pose, clip.pose_jaw[:, None],
                         clip.pose_hand.reshape(t, -1, 3)], axis=1).astype(np.float64)
    q = Rotation.from_rotvec(aa.reshape(-1, 3)).as_quat().reshape(t, -1, 4)
    aa = Rotation.from_quat(slerp(q, times, clip.fps).reshape(-1, 4)).as_rotvec().reshape(len(times), -1, 3)
    f32 = np.float32
    return MotionXClip(
        root_orient=aa[:, 0].astype(f32), pose_body=aa[:, 1:22].reshape(len(times), -1).astype(f32),
        pose_jaw=aa[:, 22].astype(f32), pose_hand=aa[:, 23:].reshape(len(times), -1).astype(f32),
        face_expr=lerp(clip.face_expr, times, clip.fps).astype(f32),
        face_shape=lerp(clip.face_shape, times, clip.fps).astype(f32),
        trans=lerp(clip.trans.astype(np.float64), times, clip.fps).astype(f32),
        betas=lerp(clip.betas, times, clip.fps).astype(f32),
        name=f"{clip.name}_speed{speed:g}", path=clip.path, fps=clip.fps,
    )  # fmt: skip


def augmented_clips(clip: MotionXClip, augment: tuple[str, ...], min_frames: int = 1) -> list[tuple[str, MotionXClip]]:
    """``(augmentation label, clip)`` for each copy of ``clip`` that ``augment`` asks for (mirror:
    one; speed: one per :data:`SPEEDS`), in a fixed order; copies under ``min_frames`` are left out.
    Each copy's name is the clip's name plus ``_mirror`` / ``_speed<factor>``."""
    out: list[tuple[str, MotionXClip]] = []
    if "mirror" in augment:
        out.append(("mirror", mirror_clip(clip)))
    if "speed" in augment:
        out += [(f"speed{s:g}", speed_clip(clip, s)) for s in SPEEDS]
    return [(label, c) for label, c in out if c.n_frames >= min_frames]
