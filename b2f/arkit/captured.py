"""ARKit weights of a captured face (a ``truth`` side), and how far it lies from a converter's range.

With the capture's own ARKit -> FLAME map (BEAT2: EMAGE's ``mat_final.npy``) the weights are its
exact inverse (:func:`b2f.arkit.inverse.arkit_from_flame`); without it, a FLAME -> ARKit converter
maps the capture's ``[expression 100, jaw 3]`` and :func:`range_report` says how much of the face
lies outside what that converter was trained on.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from b2f.arkit.converter import ArkitConverter, default_checkpoint_path, face53_to_flame103
from b2f.arkit.flame_map import FLAME_EXPR_DIM, default_arkit_to_flame
from b2f.arkit.inverse import arkit_from_flame
from b2f.motion.captured_face import CapturedFace

logger = logging.getLogger(__name__)


@dataclass
class RangeReport:
    """Per FLAME component ``(103,)``: the fraction of frames outside the training range
    ``[lo, hi]``, and the range itself."""

    outside: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    def summary(self) -> str:
        """One line: mean fraction of frames outside, components 0-49, 50-99 and the jaw."""
        o = self.outside
        return (f"frames outside the converter's training range: components 0-49 {o[:50].mean():.0%}, "
                f"50-99 {o[50:FLAME_EXPR_DIM].mean():.0%}, jaw {o[FLAME_EXPR_DIM:].mean():.0%} (mean over components)")


def map_image_range(matrix: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(lo, hi)`` ``(103,)``: the exact range of ``w @ matrix`` over weights ``w`` in ``[0, 1]^51``
    (the default map when None: the range the embedded converter's training faces span)."""
    m = default_arkit_to_flame() if matrix is None else np.asarray(matrix, np.float32)
    return np.minimum(m, 0).sum(0), np.maximum(m, 0).sum(0)


def range_report(flame103: np.ndarray, lo: np.ndarray, hi: np.ndarray, tol: float = 1e-6) -> RangeReport:
    """How much of ``flame103 (T, 103)`` lies outside ``[lo, hi]`` per component."""
    f = np.asarray(flame103, np.float32)
    out = ((f < lo - tol) | (f > hi + tol)).mean(0)
    return RangeReport(out, np.asarray(lo), np.asarray(hi))


@dataclass
class CapturedArkit:
    """A truth side's ARKit weights ``arkit (T, 51)`` and how they were made: ``method``
    (``"inverse"`` or ``"converter"``), ``note`` (a one-line account: residual or range)."""

    arkit: np.ndarray
    method: str
    note: str
    residual: np.ndarray | None = None


def captured_flame(face53: np.ndarray, capture: CapturedFace | None) -> np.ndarray:
    """The ``(T, 103)`` FLAME face of a truth side: all of the capture's coefficients where the clip
    carries them (:attr:`b2f.motion.motionx.MotionXClip.capture`), else the clip's 50 and jaw."""
    if capture is not None:
        assert capture.n_frames == len(face53)
        return capture.flame103()
    return face53_to_flame103(face53)


def captured_arkit(face53: np.ndarray, capture: CapturedFace | None, converter: ArkitConverter,
                   arkit_map: np.ndarray | None = None, where: str = "") -> CapturedArkit:
    """ARKit weights of a captured face: the exact inverse of ``arkit_map`` when given, else
    ``converter`` with a range warning (logged) when the face leaves its training range."""
    flame = captured_flame(face53, capture)
    if arkit_map is not None:
        inv = arkit_from_flame(flame, arkit_map)
        note = f"exact inverse of the ARKit->FLAME map: {inv.summary()}"
        if inv.relative.max() > 1e-3:
            logger.warning("%s: the captured face is not an image of the given ARKit->FLAME map (%s)",
                           where, inv.summary())
        return CapturedArkit(inv.arkit, "inverse", note, inv.residual)
    arkit = np.clip(converter.convert_flame(flame), 0.0, 1.0).astype(np.float32)
    if Path(converter.source).resolve() != default_checkpoint_path().resolve():
        return CapturedArkit(arkit, "converter", f"converter {converter.source} (its training range is not known)")
    report = range_report(flame, *map_image_range())
    if report.outside.max() > 0.01:
        logger.warning("%s: the captured face lies outside the embedded converter's training range (%s); its "
                       "ARKit weights are a stand-in: give the capture's ARKit->FLAME map ([model] arkit_map, "
                       "BEAT2's mat_final.npy) or a converter trained on real FLAME faces", where, report.summary())
    return CapturedArkit(arkit, "converter", f"embedded converter; {report.summary()}")
