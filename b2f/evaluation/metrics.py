"""The paper's two measures (Table 1) and the jaw angle error, as the authors' helpers define
them (OFFICIAL_B2F.md §10). Inputs are numpy arrays ``(T, D)``; results are floats."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def l2_error(pred: np.ndarray, gt: np.ndarray) -> float:
    """Frame-wise ℓ2 error: mean over frames of ``sqrt(mean_d (pred - gt)^2)`` (an RMS per
    frame, the authors' ``get_mean_l2norm``), ``(T, D)`` each."""
    pred, gt = _pair(pred, gt)
    return float(np.sqrt(((pred - gt) ** 2).mean(axis=1)).mean())


def std_difference(pred: np.ndarray, gt: np.ndarray) -> float:
    """Mean over dimensions of ``|std_t(pred) - std_t(gt)|`` (population std), ``(T, D)`` each."""
    pred, gt = _pair(pred, gt)
    return float(np.abs(pred.std(axis=0) - gt.std(axis=0)).mean())


def amplitude_ratio(pred: np.ndarray, gt: np.ndarray) -> float:
    """Motion amplitude: temporal std of ``pred`` over that of ``gt``, each summed over the
    dimensions, ``(T, D)`` each; NaN when ``gt`` does not move."""
    pred, gt = _pair(pred, gt)
    den = float(gt.std(axis=0).sum())
    return float(pred.std(axis=0).sum()) / den if den > 0 else float("nan")


def offset_error(pred: np.ndarray, gt: np.ndarray) -> float:
    """Error of the clip's resting face: RMS over dimensions of ``mean_t(pred) - mean_t(gt)``,
    ``(T, D)`` each."""
    pred, gt = _pair(pred, gt)
    return float(np.sqrt(((pred.mean(axis=0) - gt.mean(axis=0)) ** 2).mean()))


def motion_error(pred: np.ndarray, gt: np.ndarray) -> float:
    """Error in how the face moves: :func:`l2_error` of both sequences with their own temporal
    mean removed (a face that does not move scores the truth's own motion), ``(T, D)`` each."""
    pred, gt = _pair(pred, gt)
    return l2_error(pred - pred.mean(axis=0), gt - gt.mean(axis=0))


def still_motion_error(gt: np.ndarray) -> float:
    """:func:`motion_error` of any face that does not move: the truth's own motion, ``(T, D)``."""
    return motion_error(np.zeros_like(gt), gt)


def jaw_angle_error_percent(pred_jaw: np.ndarray, gt_jaw: np.ndarray) -> float:
    """Mean over frames of ``angle(R_pred R_gt^-1) / (angle(R_gt) + 1e-5) * 100``, axis-angles
    ``(T, 3)`` each."""
    pred_jaw, gt_jaw = _pair(pred_jaw, gt_jaw)
    r_p, r_g = Rotation.from_rotvec(pred_jaw), Rotation.from_rotvec(gt_jaw)
    rel = (r_p * r_g.inv()).magnitude()
    return float((rel / (r_g.magnitude() + 1e-5) * 100.0).mean())


def _pair(pred: np.ndarray, gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pred, gt = np.asarray(pred, dtype=np.float64), np.asarray(gt, dtype=np.float64)
    if pred.shape != gt.shape or pred.ndim != 2:
        raise ValueError(f"metrics need two (T, D) arrays of one shape, got {pred.shape} and {gt.shape}")
    return pred, gt
