"""A captured face carried beside a Motion-X clip, so nothing a capture holds is lost.

The Motion-X frame holds 50 FLAME expression coefficients and the jaw (``face_expr``,
``pose_jaw``). A paired body + face capture (BEAT2's ``smplxflame_30``: 100 FLAME 2020
expression coefficients, jaw and eyes as SMPL-X joints 22-24) holds more. Its whole face is
kept in a **side-car** file beside the clip, ``<clip stem>.capture.npz``::

    expressions (T, E) float32   every expression coefficient of the source (E >= 50; BEAT2: 100)
    jaw         (T, 3) float32   jaw axis-angle (the same as the clip's pose_jaw)
    eyes        (T, 6) float32   left, right eye axis-angles (zeros where the source has none)
    has_eyes    ()     bool      whether ``eyes`` came from the source
    source      ()     str       the source file's name and format, e.g. "2_scott_0_1_1.npz (beat2)"

The clip's ``face_expr`` always equals ``expressions[:, :50]``. :func:`b2f.motion.motionx.save_clip`
writes the side-car, :func:`b2f.motion.motionx.load_clip` reads it; folder scans skip it.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from contracts.files import atomic_open

#: the side-car file's name ending (``walk.npy`` -> ``walk.capture.npz``)
CAPTURE_SUFFIX = ".capture.npz"
#: the fewest expression coefficients a captured face may have (the Motion-X clip holds 50)
MIN_EXPRESSIONS = 50


@dataclass
class CapturedFace:
    """A captured face, ``T`` frames (see the module docstring for the fields)."""

    expressions: np.ndarray  # (T, E)
    jaw: np.ndarray  # (T, 3)
    eyes: np.ndarray  # (T, 6)
    has_eyes: bool = False
    source: str = ""

    def __post_init__(self) -> None:
        self.expressions = np.asarray(self.expressions, np.float32)
        self.jaw = np.asarray(self.jaw, np.float32)
        self.eyes = np.asarray(self.eyes, np.float32)
        n = self.expressions.shape[0]
        assert self.expressions.ndim == 2 and self.jaw.shape == (n, 3) and self.eyes.shape == (n, 6)

    @property
    def n_frames(self) -> int:
        return int(self.expressions.shape[0])

    @property
    def n_expressions(self) -> int:
        return int(self.expressions.shape[1])

    def slice(self, start: int, stop: int) -> CapturedFace:
        """Frames ``[start, stop)``."""
        return CapturedFace(self.expressions[start:stop].copy(), self.jaw[start:stop].copy(),
                            self.eyes[start:stop].copy(), self.has_eyes, self.source)

    def flame103(self) -> np.ndarray:
        """``(T, 103)`` ``[expression 100, jaw 3]`` (FLAME's layout; a source with fewer than 100
        coefficients is zero-padded, one with more is cut)."""
        out = np.zeros((self.n_frames, 103), np.float32)
        k = min(100, self.n_expressions)
        out[:, :k] = self.expressions[:, :k]
        out[:, 100:] = self.jaw
        return out

    def is_still(self) -> bool:
        """Whether every coefficient and the jaw are zero (a body-only file's "face")."""
        return not (np.any(self.expressions) or np.any(self.jaw))


def capture_path(clip_path: str | Path) -> Path:
    """The side-car of the clip file ``clip_path`` (``a/walk.npy`` -> ``a/walk.capture.npz``)."""
    p = Path(clip_path)
    return p.with_name(p.stem + CAPTURE_SUFFIX)


def is_capture_file(path: str | Path) -> bool:
    """Whether ``path`` is a captured-face side-car (not a clip)."""
    return Path(path).name.lower().endswith(CAPTURE_SUFFIX)


def save_capture(face: CapturedFace, path: str | Path) -> Path:
    """Write ``face`` to ``path`` atomically (the layout of the module docstring)."""
    path = Path(path)
    with atomic_open(path) as fh:
        np.savez(fh, expressions=face.expressions, jaw=face.jaw, eyes=face.eyes,
                 has_eyes=np.bool_(face.has_eyes), source=np.str_(face.source))
    return path


def load_capture(path: str | Path, n_frames: int | None = None) -> CapturedFace:
    """Read a side-car; ``n_frames`` (the clip's) must match.

    Raises ``ValueError`` naming the file for an unreadable side-car, a missing key, a wrong width
    or frame count, or NaN/inf.
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise ValueError(f"{path}: unreadable captured-face side-car ({type(exc).__name__}: {exc})") from None
    missing = [k for k in ("expressions", "jaw") if k not in data]
    if missing:
        raise ValueError(f"{path}: captured-face side-car lacks {', '.join(missing)}")
    expr, jaw = np.asarray(data["expressions"]), np.asarray(data["jaw"])
    n = expr.shape[0] if expr.ndim == 2 else -1
    if expr.ndim != 2 or expr.shape[1] < MIN_EXPRESSIONS:
        raise ValueError(f"{path}: 'expressions' must be (T, >= {MIN_EXPRESSIONS}), got {expr.shape}")
    eyes = np.asarray(data.get("eyes", np.zeros((n, 6))))
    for key, arr, width in (("jaw", jaw, 3), ("eyes", eyes, 6)):
        if arr.shape != (n, width):
            raise ValueError(f"{path}: {key!r} must be ({n}, {width}), got {arr.shape}")
    if n_frames is not None and n != n_frames:
        raise ValueError(f"{path}: captured face has {n} frames, its clip {n_frames}")
    for key, arr in (("expressions", expr), ("jaw", jaw), ("eyes", eyes)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{path}: {key!r} contains NaN/inf")
    return CapturedFace(expr, jaw, eyes, bool(data.get("has_eyes", False)), str(data.get("source", "")))
