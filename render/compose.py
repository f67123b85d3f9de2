"""Cameras that follow the root, the face inset (picture-in-picture) and the A|B composition.

Each side is a full-body view with a face close-up in its top-right corner; the two sides sit
next to each other with a dark divider and "A" / "B" labels in their top-left corners, in a band
the figure stays out of: the body camera is fitted (:func:`fit_camera`) so every frame's joints,
raised hands included, fall inside ``RenderConfig.figure_box`` (below the label band, left of
the inset).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from render.config import RenderConfig

_FOOT_JOINTS = ("left_foot", "right_foot", "left_ankle", "right_ankle")
#: height of the soles below the foot joints (b2f.motion.skeleton.DEFAULT_FOOT_HEIGHT)
SOLE_BELOW_FOOT_JOINT = 0.05


def _look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    back = eye - target
    back = back / np.linalg.norm(back)
    right = np.cross([0.0, 1.0, 0.0], back)
    right = right / np.linalg.norm(right)
    up = np.cross(back, right)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = right, up, back, eye
    return pose


def _heading_xz(root_rotations: np.ndarray) -> np.ndarray:
    """``(T, 2)`` unit forward (+z of the root) projected on the ground, per frame."""
    fwd = root_rotations[:, [0, 2], 2]  # (T, 2) x and z of R @ [0, 0, 1]
    norm = np.linalg.norm(fwd, axis=1, keepdims=True)
    fwd = np.where(norm > 1e-6, fwd / np.maximum(norm, 1e-6), np.array([0.0, 1.0]))
    return fwd


@dataclass
class Stage:
    """What the cameras of a pair share: the main camera's heading and the floor height.

    Attributes
    ----------
    heading : ``(2,)`` unit xz vector; the main camera looks along ``-heading`` at the body.
    floor_y : floor height in metres.
    """

    heading: np.ndarray
    floor_y: float

    @classmethod
    def from_motion(cls, positions: np.ndarray, rotations: np.ndarray, names: tuple[str, ...]) -> Stage:
        """Mean body heading and the lowest sole of a clip (``positions (T, J, 3)``)."""
        mean = _heading_xz(rotations[:, 0]).mean(axis=0)
        n = np.linalg.norm(mean)
        heading = mean / n if n > 1e-3 else _heading_xz(rotations[:1, 0])[0]
        feet = [names.index(j) for j in _FOOT_JOINTS if j in names]
        low = positions[:, feet, 1].min() if feet else positions[:, :, 1].min()
        return cls(heading=heading, floor_y=float(low) - SOLE_BELOW_FOOT_JOINT)


@dataclass
class CameraFit:
    """A body camera fitted to a clip: its axes and its eye relative to the followed ground point.

    Attributes
    ----------
    rotation : ``(3, 3)`` camera axes as columns (right, up, back; the camera looks down -back).
    offset : ``(3,)`` eye minus the ground point under the root (world metres).
    """

    rotation: np.ndarray
    offset: np.ndarray


#: padding (metres) around the joints the fit keeps in frame: hands reach past the wrist, the
#: head's top lies above the head joint, limbs have thickness
_FIT_PAD = {"left_wrist": 0.2, "right_wrist": 0.2, "head": 0.26, "left_foot": 0.12, "right_foot": 0.12}
_FIT_PAD_DEFAULT = 0.12


def camera_rotation(stage: Stage, config: RenderConfig) -> np.ndarray:
    """``(3, 3)`` body camera axes: looking along ``-heading``, pitched down as the fixed camera is."""
    h = np.array([stage.heading[0], 0.0, stage.heading[1]])
    pitch = np.arctan2(config.camera_height - config.camera_target_height, config.camera_distance)
    back = np.cos(pitch) * h + np.array([0.0, np.sin(pitch), 0.0])
    right = np.cross([0.0, 1.0, 0.0], back)
    right /= np.linalg.norm(right)
    return np.stack([right, np.cross(back, right), back], axis=1)


def fit_points(positions: np.ndarray, names: tuple[str, ...], floor_y: float) -> np.ndarray:
    """``(T * J, 3)`` joint positions ``(T, J, 3)`` relative to each frame's ground point (root on
    the floor), and ``(T * J,)`` their padding radii, for :func:`fit_camera`."""
    ground = positions[:, :1].copy()
    ground[..., 1] = floor_y
    rel = positions - ground
    pad = np.array([_FIT_PAD.get(n, _FIT_PAD_DEFAULT) for n in names[: positions.shape[1]]])
    return rel.reshape(-1, 3), np.tile(pad, len(positions))


def fit_camera(stage: Stage, points: np.ndarray, radii: np.ndarray, config: RenderConfig) -> CameraFit:
    """The nearest body camera (fixed axes, :func:`camera_rotation`) that shows every point
    ``(N, 3)`` (relative to the followed ground point) with its padding ``radii (N,)`` inside
    ``config.figure_box()``, centred in it.

    For fixed axes the constraints are linear in the eye ``e`` (camera-axis coordinates): a point
    ``q`` is inside ``[l, r] x [b, t]`` (tangents) when ``l <= (q_x - e_x) / (e_z - q_z) <= r``
    (and so for y), so the least ``e_z`` is closed-form and ``e_x``, ``e_y`` centre the interval.
    """
    rot = camera_rotation(stage, config)
    floor = np.array([[0.0, 0.0, 0.0]])
    q = np.concatenate([points, floor]) @ rot  # (N, 3) in camera axes
    rad = np.concatenate([radii, [0.0]])
    f = 0.5 * config.height / np.tan(np.radians(config.camera_yfov_deg) / 2)
    x0, y0, x1, y1 = config.figure_box()
    lo_x, hi_x = (x0 - config.width / 2) / f, (x1 - config.width / 2) / f
    lo_y, hi_y = (config.height / 2 - y1) / f, (config.height / 2 - y0) / f
    # padded extremes (a sphere of radius r widens the point's extent by r on each axis)
    ez = max(
        (np.max(q[:, 0] + rad + hi_x * q[:, 2]) - np.min(q[:, 0] - rad + lo_x * q[:, 2])) / (hi_x - lo_x),
        (np.max(q[:, 1] + rad + hi_y * q[:, 2]) - np.min(q[:, 1] - rad + lo_y * q[:, 2])) / (hi_y - lo_y),
        float(np.max(q[:, 2] + rad)) + 0.6,
    )
    ex = 0.5 * ((np.max(q[:, 0] + rad + hi_x * q[:, 2]) - hi_x * ez) + (np.min(q[:, 0] - rad + lo_x * q[:, 2]) - lo_x * ez))
    ey = 0.5 * ((np.max(q[:, 1] + rad + hi_y * q[:, 2]) - hi_y * ez) + (np.min(q[:, 1] - rad + lo_y * q[:, 2]) - lo_y * ez))
    return CameraFit(rotation=rot, offset=rot @ np.array([ex, ey, ez]))


def main_camera_pose(stage: Stage, root: np.ndarray, config: RenderConfig, fit: CameraFit | None = None) -> np.ndarray:
    """``(4, 4)`` full-body camera for a root position ``(3,)``: in front of the body along the
    stage heading, at a fixed height above the floor, following the root on the ground; with
    ``fit`` (:func:`fit_camera`) at the fitted offset, else at ``config``'s fixed distance."""
    if fit is not None:
        pose = np.eye(4)
        pose[:3, :3] = fit.rotation
        pose[:3, 3] = np.array([root[0], stage.floor_y, root[2]]) + fit.offset
        return pose
    h = np.array([stage.heading[0], 0.0, stage.heading[1]])
    side = np.cross([0.0, 1.0, 0.0], h)  # the character's left on the ground
    ground = np.array([root[0], stage.floor_y, root[2]]) + config.camera_lateral * side
    target = ground + np.array([0.0, config.camera_target_height, 0.0])
    eye = ground + h * config.camera_distance + np.array([0.0, config.camera_height, 0.0])
    return _look_at(eye, target)


def project(points: np.ndarray, camera_pose: np.ndarray, yfov_deg: float, width: int, height: int) -> np.ndarray:
    """Pixel coordinates ``(N, 2)`` (x right, y down) of world ``points (N, 3)``."""
    world_to_cam = np.linalg.inv(camera_pose)
    p = points @ world_to_cam[:3, :3].T + world_to_cam[:3, 3]
    f = 0.5 * height / np.tan(np.radians(yfov_deg) / 2)
    x = width / 2 + f * p[:, 0] / -p[:, 2]
    y = height / 2 - f * p[:, 1] / -p[:, 2]
    return np.stack([x, y], 1)


def head_box(head: np.ndarray, camera_pose: np.ndarray, config: RenderConfig, radius: float = 0.17) -> tuple[int, int, int, int]:
    """``(x0, y0, x1, y1)`` pixel box of one side's main view that contains the head (a sphere
    of ``radius`` metres around the head centre), clipped to the side."""
    offsets = np.array([[dx, dy, dz] for dx in (-1, 1) for dy in (-1, 1) for dz in (-1, 1)], float) * radius
    px = project(head + offsets, camera_pose, config.camera_yfov_deg, config.width, config.height)
    x0, y0 = np.floor(px.min(axis=0)).astype(int)
    x1, y1 = np.ceil(px.max(axis=0)).astype(int)
    return max(x0, 0), max(y0, 0), min(x1, config.width), min(y1, config.height)


def _label_patch(text: str, size: int) -> tuple[np.ndarray, np.ndarray]:
    """An RGB patch and its ``(h, w, 1)`` alpha: a white letter on a dark rounded box."""
    w = int(size * 1.0)
    img = Image.new("RGBA", (w, size), (0, 0, 0, 0))
    draw = ImageDraw.Draw(img)
    draw.rounded_rectangle((0, 0, w - 1, size - 1), radius=size // 5, fill=(20, 24, 32, 210))
    font = ImageFont.load_default(size=int(size * 0.72))
    draw.text((w / 2, size / 2), text, fill=(255, 255, 255, 255), font=font, anchor="mm")
    arr = np.asarray(img).astype(np.float32) / 255.0
    return arr[..., :3] * 255.0, arr[..., 3:4]


def _copy_rgb(dst: np.ndarray, src: np.ndarray) -> None:
    """``dst (H, W, 3) = src (H, W, 3|4)[..., :3]`` one channel at a time (three times faster than
    numpy's copy of an RGBA array's RGB view: 0.3 against 1.0 ms for 512 x 512)."""
    for ch in range(3):
        dst[..., ch] = src[..., ch]


class Compositor:
    """Builds side-by-side frames ``(height, 2 * width, 3)`` uint8 from the four renders."""

    def __init__(self, config: RenderConfig, labels: tuple[str, str] = ("A", "B")) -> None:
        self.config = config
        self.labels = [_label_patch(t, config.label_size) for t in labels]
        self.label_origin = (config.inset_margin, config.inset_margin)
        self._out = np.empty((config.height, 2 * config.width, 3), dtype=np.uint8)

    def label_box(self) -> tuple[int, int, int, int]:
        """``(x0, y0, x1, y1)`` of the label inside one side."""
        x0, y0 = self.label_origin
        h, w = self.labels[0][0].shape[:2]
        return x0, y0, x0 + w, y0 + h

    def compose(self, left: tuple[np.ndarray, np.ndarray], right: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        """``left`` and ``right`` are ``(main (H, W, 3|4), inset (S, S, 3|4))`` (RGB or RGBA); the
        returned array is
        overwritten by the next call."""
        c = self.config
        out = self._out  # reused: callers copy or write it out before the next frame
        x0, y0, x1, y1 = c.inset_box()
        b = c.inset_border
        lx0, ly0, lx1, ly1 = self.label_box()
        for k, (main, inset) in enumerate((left, right)):
            ox = k * c.width
            side = out[:, ox : ox + c.width]
            _copy_rgb(side, main)
            side[y0:y1, x0:x1] = 245  # border
            _copy_rgb(side[y0 + b : y1 - b, x0 + b : x1 - b], inset[b : c.inset_size - b, b : c.inset_size - b])
            rgb, alpha = self.labels[k]
            region = side[ly0:ly1, lx0:lx1].astype(np.float32)
            side[ly0:ly1, lx0:lx1] = (region * (1 - alpha) + rgb * alpha + 0.5).astype(np.uint8)
        half = c.divider // 2
        out[:, c.width - half : c.width + half] = 25
        return out
