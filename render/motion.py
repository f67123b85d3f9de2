"""What one side of a stimulus shows: a body motion and a face track."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from b2f.arkit.names import N_ARKIT
from b2f.motion.skeleton import SMPLX_JOINT_NAMES, Skeleton
from contracts.face import FACE_DIM


@dataclass
class BodyMotion:
    """SMPL-X body motion at 30 fps (Motion-X world: y up, metres).

    Attributes
    ----------
    root_orient : ``(T, 3)`` axis-angle of the pelvis.
    body_pose : ``(T, 21, 3)`` local axis-angles of body joints 1..21.
    trans : ``(T, 3)`` root translation.
    """

    root_orient: np.ndarray
    body_pose: np.ndarray
    trans: np.ndarray

    def __post_init__(self) -> None:
        self.root_orient = np.asarray(self.root_orient, dtype=np.float32)
        self.body_pose = np.asarray(self.body_pose, dtype=np.float32)
        self.trans = np.asarray(self.trans, dtype=np.float32)
        if self.body_pose.ndim == 2 and self.body_pose.shape[1] == 63:
            self.body_pose = self.body_pose.reshape(-1, 21, 3)
        t = len(self.root_orient)
        if self.root_orient.shape != (t, 3) or self.body_pose.shape != (t, 21, 3) or self.trans.shape != (t, 3):
            raise ValueError(
                f"body motion: root_orient {self.root_orient.shape}, body_pose {self.body_pose.shape}, "
                f"trans {self.trans.shape} must be (T, 3), (T, 21, 3), (T, 3)"
            )
        if t == 0:
            raise ValueError("body motion has no frames")

    @property
    def n_frames(self) -> int:
        return len(self.root_orient)

    @classmethod
    def from_clip(cls, clip) -> BodyMotion:
        """From a :class:`b2f.motion.motionx.MotionXClip`."""
        return cls(clip.root_orient, clip.body_pose, clip.trans)

    def take(self, index: np.ndarray) -> BodyMotion:
        """The frames ``index`` (any integer array) as a new motion."""
        return BodyMotion(self.root_orient[index], self.body_pose[index], self.trans[index])


@dataclass
class SideSpec:
    """One side of a pair.

    Attributes
    ----------
    body : the body motion (``T`` frames).
    arkit : ``(T, 51)`` ARKit weights in ``ARKIT_NAMES`` order (the procedural avatar's face).
    skeleton : rest skeleton for the procedural avatar; ``None``: ``b2f.motion.skeleton.default_skeleton()``.
    flame : ``(T, 53)`` ``[expression 50, jaw 3]``; needed instead of ``arkit`` when
        ``RenderConfig.smplx_model`` renders the real SMPL-X mesh.
    """

    body: BodyMotion
    arkit: np.ndarray | None = None
    skeleton: Skeleton | None = None
    flame: np.ndarray | None = None

    def __post_init__(self) -> None:
        t = self.body.n_frames
        if self.arkit is not None:
            self.arkit = np.asarray(self.arkit, dtype=np.float32)
            if self.arkit.shape != (t, N_ARKIT):
                raise ValueError(f"side: arkit must be ({t}, {N_ARKIT}) to match the body, got {self.arkit.shape}")
        if self.flame is not None:
            self.flame = np.asarray(self.flame, dtype=np.float32)
            if self.flame.shape != (t, FACE_DIM):
                raise ValueError(f"side: flame must be ({t}, {FACE_DIM}) to match the body, got {self.flame.shape}")
        if self.arkit is None and self.flame is None:
            raise ValueError(f"side: give arkit (T, {N_ARKIT}) or flame (T, {FACE_DIM})")

    @property
    def n_frames(self) -> int:
        return self.body.n_frames


def demo_body(n_frames: int, fps: int = 30) -> BodyMotion:
    """A procedural body motion (arms lowered, swaying, waving the right arm, stepping sideways
    and turning a little) for benchmarks, docs and tests: ``T = n_frames``."""
    t = np.arange(n_frames) / fps
    j = {name: SMPLX_JOINT_NAMES.index(name) - 1 for name in SMPLX_JOINT_NAMES[1:22]}
    pose = np.zeros((n_frames, 21, 3), dtype=np.float32)
    pose[:, j["left_shoulder"], 2] = -1.15 + 0.15 * np.sin(2 * np.pi * 0.5 * t)
    pose[:, j["right_shoulder"], 2] = 0.35 + 0.35 * np.sin(2 * np.pi * 0.7 * t)  # raised, waving
    pose[:, j["right_elbow"], 1] = 1.2 + 0.5 * np.sin(2 * np.pi * 1.4 * t)
    pose[:, j["left_elbow"], 1] = -0.4
    pose[:, j["spine2"], 0] = 0.08 * np.sin(2 * np.pi * 0.4 * t)
    pose[:, j["neck"], 1] = 0.25 * np.sin(2 * np.pi * 0.3 * t)
    pose[:, j["head"], 0] = 0.1 * np.sin(2 * np.pi * 0.5 * t)
    for side, phase in (("left", 0.0), ("right", np.pi)):
        pose[:, j[f"{side}_hip"], 0] = -0.25 * np.maximum(np.sin(2 * np.pi * 0.8 * t + phase), 0)
        pose[:, j[f"{side}_knee"], 0] = 0.5 * np.maximum(np.sin(2 * np.pi * 0.8 * t + phase), 0)
    root = np.zeros((n_frames, 3), dtype=np.float32)
    root[:, 1] = 0.35 * np.sin(2 * np.pi * 0.15 * t)  # turning
    trans = np.zeros((n_frames, 3), dtype=np.float32)
    trans[:, 0] = 0.4 * np.sin(2 * np.pi * 0.1 * t)
    trans[:, 1] = 0.93 + 0.01 * np.sin(2 * np.pi * 1.6 * t)
    return BodyMotion(root, pose, trans)
