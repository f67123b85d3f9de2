"""Batched rotation conversions in torch (axis-angle, matrices, 6D, quaternions).

All functions accept any leading batch shape ``(...)`` and keep it. The 6D representation follows
the authors' code (OFFICIAL_B2F.md §1/§7): the first two **columns** of the matrix, column 0 then
column 1, i.e. ``(R00, R10, R20, R01, R11, R21)``. Quaternions are ``(w, x, y, z)``.
"""

from __future__ import annotations

import torch

_EPS = 1e-8


def _skew(v: torch.Tensor) -> torch.Tensor:
    """Cross-product matrices of ``v`` ``(..., 3)`` -> ``(..., 3, 3)``."""
    x, y, z = v.unbind(-1)
    o = torch.zeros_like(x)
    return torch.stack([o, -z, y, z, o, -x, -y, x, o], dim=-1).reshape(v.shape[:-1] + (3, 3))


def axis_angle_to_matrix(aa: torch.Tensor) -> torch.Tensor:
    """Rodrigues' formula: axis-angle ``(..., 3)`` (radians) -> rotation matrices ``(..., 3, 3)``.

    Uses a Taylor expansion near zero so the zero rotation is exact and gradients are finite.
    """
    theta2 = (aa * aa).sum(-1, keepdim=True)  # (..., 1)
    theta = torch.sqrt(theta2.clamp_min(_EPS * _EPS))
    small = theta2 < 1e-8
    # sin(t)/t and (1-cos(t))/t^2, with series for small angles
    a = torch.where(small, 1.0 - theta2 / 6.0, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta2 / 24.0, (1.0 - torch.cos(theta)) / theta2.clamp_min(1e-12))
    k = _skew(aa)  # (..., 3, 3)
    eye = torch.eye(3, dtype=aa.dtype, device=aa.device).expand(k.shape)
    return eye + a[..., None] * k + b[..., None] * (k @ k)


def matrix_to_quaternion(m: torch.Tensor) -> torch.Tensor:
    """Rotation matrices ``(..., 3, 3)`` -> unit quaternions ``(..., 4)`` (w, x, y, z), w >= 0."""
    m00, m01, m02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    m10, m11, m12 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    m20, m21, m22 = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    # four candidate solutions; pick the numerically best (largest denominator) per element
    qw = torch.sqrt((1.0 + m00 + m11 + m22).clamp_min(0.0)) * 0.5
    qx = torch.sqrt((1.0 + m00 - m11 - m22).clamp_min(0.0)) * 0.5
    qy = torch.sqrt((1.0 - m00 + m11 - m22).clamp_min(0.0)) * 0.5
    qz = torch.sqrt((1.0 - m00 - m11 + m22).clamp_min(0.0)) * 0.5
    cands = torch.stack(
        [
            torch.stack(
                [
                    qw,
                    (m21 - m12) / (4 * qw.clamp_min(_EPS)),
                    (m02 - m20) / (4 * qw.clamp_min(_EPS)),
                    (m10 - m01) / (4 * qw.clamp_min(_EPS)),
                ],
                -1,
            ),
            torch.stack(
                [
                    (m21 - m12) / (4 * qx.clamp_min(_EPS)),
                    qx,
                    (m01 + m10) / (4 * qx.clamp_min(_EPS)),
                    (m02 + m20) / (4 * qx.clamp_min(_EPS)),
                ],
                -1,
            ),
            torch.stack(
                [
                    (m02 - m20) / (4 * qy.clamp_min(_EPS)),
                    (m01 + m10) / (4 * qy.clamp_min(_EPS)),
                    qy,
                    (m12 + m21) / (4 * qy.clamp_min(_EPS)),
                ],
                -1,
            ),
            torch.stack(
                [
                    (m10 - m01) / (4 * qz.clamp_min(_EPS)),
                    (m02 + m20) / (4 * qz.clamp_min(_EPS)),
                    (m12 + m21) / (4 * qz.clamp_min(_EPS)),
                    qz,
                ],
                -1,
            ),
        ],
        dim=-2,
    )  # (..., 4 candidates, 4)
    best = torch.stack([qw, qx, qy, qz], -1).argmax(-1)  # (...)
    q = torch.gather(cands, -2, best[..., None, None].expand(best.shape + (1, 4))).squeeze(-2)
    q = q * torch.where(q[..., :1] < 0, -1.0, 1.0)
    return q / q.norm(dim=-1, keepdim=True).clamp_min(_EPS)


def quaternion_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """Quaternions ``(..., 4)`` (w, x, y, z; normalised here) -> rotation matrices ``(..., 3, 3)``."""
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    w, x, y, z = q.unbind(-1)
    rows = [
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ]  # fmt: skip
    return torch.stack(rows, -1).reshape(q.shape[:-1] + (3, 3))


def quaternion_to_axis_angle(q: torch.Tensor) -> torch.Tensor:
    """Quaternions ``(..., 4)`` (w, x, y, z) -> axis-angle ``(..., 3)`` with angle in [0, pi]."""
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    q = q * torch.where(q[..., :1] < 0, -1.0, 1.0)
    xyz = q[..., 1:]
    s = xyz.norm(dim=-1, keepdim=True)
    angle = 2.0 * torch.atan2(s, q[..., :1])
    small = s < 1e-6
    # angle/s -> 2/w for small s (series)
    factor = torch.where(small, 2.0 / q[..., :1].clamp_min(_EPS), angle / s.clamp_min(1e-12))
    return xyz * factor


def matrix_to_axis_angle(m: torch.Tensor) -> torch.Tensor:
    """Rotation matrices ``(..., 3, 3)`` -> axis-angle ``(..., 3)`` (angle in [0, pi])."""
    return quaternion_to_axis_angle(matrix_to_quaternion(m))


def axis_angle_to_quaternion(aa: torch.Tensor) -> torch.Tensor:
    """Axis-angle ``(..., 3)`` -> quaternions ``(..., 4)`` (w, x, y, z)."""
    theta = aa.norm(dim=-1, keepdim=True)
    half = 0.5 * theta
    small = theta < 1e-6
    k = torch.where(small, 0.5 - theta * theta / 48.0, torch.sin(half) / theta.clamp_min(1e-12))
    return torch.cat([torch.cos(half), aa * k], dim=-1)


def matrix_to_rot6d(m: torch.Tensor) -> torch.Tensor:
    """Rotation matrices ``(..., 3, 3)`` -> 6D ``(..., 6)`` = column 0 then column 1
    (``R00, R10, R20, R01, R11, R21``), as in the authors' feature code."""
    return torch.cat([m[..., :, 0], m[..., :, 1]], dim=-1)


def rot6d_to_matrix(d6: torch.Tensor) -> torch.Tensor:
    """6D ``(..., 6)`` (two columns) -> rotation matrices ``(..., 3, 3)`` by Gram-Schmidt.

    Exact inverse of :func:`matrix_to_rot6d` for rotation matrices.
    """
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1 = a1 / a1.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    a2 = a2 - (b1 * a2).sum(-1, keepdim=True) * b1
    b2 = a2 / a2.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    b3 = torch.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], dim=-1)  # columns


def yaw_matrix(angle: torch.Tensor) -> torch.Tensor:
    """Rotation about +y by ``angle`` ``(...)`` radians -> ``(..., 3, 3)``."""
    c, s = torch.cos(angle), torch.sin(angle)
    o, one = torch.zeros_like(angle), torch.ones_like(angle)
    return torch.stack([c, o, s, o, one, o, -s, o, c], -1).reshape(angle.shape + (3, 3))
