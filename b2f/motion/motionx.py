"""Motion-X SMPL-X clip reader and writer.

A Motion-X clip is a ``(T, 322)`` array at 30 fps laid out as::

    root_orient 3 | pose_body 63 | pose_hand 90 | pose_jaw 3 | face_expr 50 | face_shape 100
    | trans 3 | betas 10

The same content is accepted as ``.npz`` with one named key per field (``betas`` may be ``(10,)``).
A clip imported from a paired body + face capture carries its whole captured face in a side-car
``<stem>.capture.npz`` (:mod:`b2f.motion.captured_face`), read and written with the clip.
Bad files raise a one-line ``ValueError`` naming the file; :func:`load_directory` skips and reports
them instead.
"""

from __future__ import annotations

import logging
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from b2f.motion.captured_face import (
    CapturedFace,
    capture_path,
    is_capture_file,
    load_capture,
    save_capture,
)
from contracts.face import FPS as CONTRACT_FPS
from contracts.files import atomic_open

logger = logging.getLogger(__name__)

#: frames per second as a float (clips carry ``fps`` as float); the value is :data:`contracts.face.FPS`
FPS = float(CONTRACT_FPS)
#: (field name, width) in the order of the 322-dim frame
LAYOUT: tuple[tuple[str, int], ...] = (
    ("root_orient", 3),
    ("pose_body", 63),
    ("pose_hand", 90),
    ("pose_jaw", 3),
    ("face_expr", 50),
    ("face_shape", 100),
    ("trans", 3),
    ("betas", 10),
)
FRAME_DIM = sum(w for _, w in LAYOUT)  # 322
#: field -> slice into the 322-dim frame
SLICES: dict[str, slice] = {}
_start = 0
for _name, _width in LAYOUT:
    SLICES[_name] = slice(_start, _start + _width)
    _start += _width
del _start, _name, _width

CLIP_SUFFIXES = (".npy", ".npz")


@dataclass
class MotionXClip:
    """One Motion-X clip as named float32 arrays (``T`` frames).

    Attributes
    ----------
    root_orient (T, 3), pose_body (T, 63), pose_hand (T, 90), pose_jaw (T, 3),
    face_expr (T, 50), face_shape (T, 100), trans (T, 3), betas (T, 10) : the fields.
    name : clip name (file stem). path : source file, if any. fps : frame rate.
    capture : the whole captured face of a paired capture (all its expression coefficients, jaw,
        eyes; :class:`b2f.motion.captured_face.CapturedFace`), or None.
    """

    root_orient: np.ndarray
    pose_body: np.ndarray
    pose_hand: np.ndarray
    pose_jaw: np.ndarray
    face_expr: np.ndarray
    face_shape: np.ndarray
    trans: np.ndarray
    betas: np.ndarray
    name: str = "clip"
    path: Path | None = None
    fps: float = FPS
    capture: CapturedFace | None = None

    @property
    def n_frames(self) -> int:
        return int(self.root_orient.shape[0])

    @property
    def body_pose(self) -> np.ndarray:
        """``(T, 21, 3)`` local axis-angles of body joints 1..21."""
        return self.pose_body.reshape(-1, 21, 3)

    def to_array(self) -> np.ndarray:
        """``(T, 322)`` float32 in the Motion-X layout."""
        return np.concatenate([getattr(self, n) for n, _ in LAYOUT], axis=1).astype(np.float32)

    def slice(self, start: int, stop: int) -> MotionXClip:
        """Frames ``[start, stop)`` as a new clip (same name, path, fps)."""
        arrays = {n: getattr(self, n)[start:stop].copy() for n, _ in LAYOUT}
        capture = None if self.capture is None else self.capture.slice(start, stop)
        return MotionXClip(**arrays, name=self.name, path=self.path, fps=self.fps, capture=capture)

    @classmethod
    def from_array(
        cls, array: np.ndarray, name: str = "clip", path: Path | None = None, fps: float = FPS
    ) -> MotionXClip:
        """Build from a ``(T, 322)`` array (validated)."""
        where = str(path) if path is not None else name
        arr = _validate_2d(np.asarray(array), FRAME_DIM, where)
        return cls(
            **{n: arr[:, s].copy() for n, s in SLICES.items()}, name=name, path=path, fps=fps
        )


def _validate_2d(arr: np.ndarray, width: int, where: str, what: str = "array") -> np.ndarray:
    if arr.dtype.kind not in "fiu":
        raise ValueError(f"{where}: {what} has non-numeric dtype {arr.dtype}")
    if arr.ndim != 2:
        raise ValueError(f"{where}: {what} must have rank 2 (T, {width}), got shape {arr.shape}")
    if arr.shape[1] != width:
        raise ValueError(f"{where}: {what} must have width {width}, got shape {arr.shape}")
    arr = arr.astype(np.float32)
    bad = ~np.isfinite(arr)
    if bad.any():
        frame = int(np.argwhere(bad)[0][0])
        raise ValueError(f"{where}: {what} contains NaN/inf (first at frame {frame})")
    return arr


def _from_npz(path: Path) -> np.ndarray:
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise ValueError(f"{path}: unreadable .npz ({type(exc).__name__}: {exc})") from None
    missing = [n for n, _ in LAYOUT if n not in data]
    if missing:
        raise ValueError(f"{path}: .npz lacks key(s) {', '.join(missing)}")
    t = np.asarray(data["root_orient"]).shape[0] if np.asarray(data["root_orient"]).ndim >= 1 else 0
    cols = []
    for n, w in LAYOUT:
        a = np.asarray(data[n])
        if n == "betas" and a.ndim == 1:
            a = np.broadcast_to(a, (t, a.shape[0]))
        if a.ndim != 2 or a.shape != (t, w):
            raise ValueError(f"{path}: key {n!r} must have shape ({t}, {w}), got {a.shape}")
        cols.append(a)
    return np.concatenate(cols, axis=1) if t else np.zeros((0, FRAME_DIM))


def load_clip(path: str | Path, min_frames: int = 1) -> MotionXClip:
    """Read one Motion-X clip (``.npy`` (T, 322) or ``.npz`` with named keys).

    Raises
    ------
    FileNotFoundError : the file does not exist.
    ValueError : unreadable, wrong rank/width, NaN/inf, or fewer than ``min_frames`` frames.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such clip file")
    suffix = path.suffix.lower()
    if suffix == ".npy":
        try:
            arr = np.load(path, allow_pickle=False)
        except (OSError, ValueError, EOFError) as exc:
            raise ValueError(f"{path}: unreadable .npy ({type(exc).__name__}: {exc})") from None
    elif suffix == ".npz":
        arr = _from_npz(path)
    else:
        raise ValueError(f"{path}: clip file must be .npy or .npz, got {suffix or 'no suffix'!r}")
    arr = _validate_2d(np.asarray(arr), FRAME_DIM, str(path), "clip")
    if arr.shape[0] < min_frames:
        raise ValueError(f"{path}: clip has {arr.shape[0]} frames, at least {min_frames} needed")
    clip = MotionXClip.from_array(arr, name=path.stem, path=path)
    side = capture_path(path)
    if side.is_file():
        clip.capture = load_capture(side, clip.n_frames)
    return clip


def save_clip(clip: MotionXClip, path: str | Path) -> Path:
    """Write ``clip`` atomically: ``.npy`` as (T, 322) float32, ``.npz`` with named keys; its
    captured face (if any) as the side-car ``<stem>.capture.npz`` (a stale side-car is removed)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    suffix = path.suffix.lower()
    if suffix not in CLIP_SUFFIXES:
        raise ValueError(f"{path}: clip file must be .npy or .npz")
    with atomic_open(path) as fh:
        if suffix == ".npy":
            np.save(fh, clip.to_array())
        else:
            np.savez(fh, **{n: getattr(clip, n).astype(np.float32) for n, _ in LAYOUT})
    side = capture_path(path)
    if clip.capture is not None:
        save_capture(clip.capture, side)
    else:
        side.unlink(missing_ok=True)
    return path


@dataclass
class DirectoryLoad:
    """Result of :func:`load_directory`: the good clips and ``(path, message)`` per bad file."""

    clips: list[MotionXClip] = field(default_factory=list)
    errors: list[tuple[Path, str]] = field(default_factory=list)


def find_clip_files(root: str | Path) -> list[Path]:
    """All ``.npy``/``.npz`` files below ``root`` (sorted, hidden files skipped)."""
    root = Path(root)
    if not root.is_dir():
        raise NotADirectoryError(f"{root}: not a directory")
    return sorted(
        p
        for p in root.rglob("*")
        if p.suffix.lower() in CLIP_SUFFIXES and p.is_file() and not p.name.startswith(".")
        and not is_capture_file(p)
    )


def load_directory(root: str | Path, min_frames: int = 1) -> DirectoryLoad:
    """Load every clip below ``root`` (a Motion-X-style tree ``<subset>/<folder>/<clip>.npy``).

    Bad files are skipped, logged as warnings and listed in ``errors``; the walk never aborts.
    """
    result = DirectoryLoad()
    for p in find_clip_files(root):
        try:
            result.clips.append(load_clip(p, min_frames=min_frames))
        except (ValueError, OSError) as exc:
            logger.warning("skipping %s", exc)
            result.errors.append((p, str(exc)))
    logger.info("loaded %d clips from %s (%d skipped)", len(result.clips), root, len(result.errors))
    return result
