"""Rotation conversions: round trips and the 6D column convention."""

from __future__ import annotations

import math

import torch

from b2f.motion.rotations import (
    axis_angle_to_matrix,
    axis_angle_to_quaternion,
    matrix_to_axis_angle,
    matrix_to_quaternion,
    matrix_to_rot6d,
    quaternion_to_matrix,
    rot6d_to_matrix,
    yaw_matrix,
)


def _random_axis_angle(n: int, max_angle: float = 3.1) -> torch.Tensor:
    g = torch.Generator().manual_seed(0)
    axis = torch.nn.functional.normalize(
        torch.randn(n, 3, generator=g, dtype=torch.float64), dim=-1
    )
    return axis * torch.rand(n, 1, generator=g, dtype=torch.float64) * max_angle


def test_axis_angle_matrix_round_trip():
    aa = _random_axis_angle(500)
    r = axis_angle_to_matrix(aa)
    torch.testing.assert_close(
        r @ r.transpose(-1, -2), torch.eye(3, dtype=torch.float64).expand(500, 3, 3)
    )
    torch.testing.assert_close(matrix_to_axis_angle(r), aa, atol=1e-9, rtol=0)
    tiny = aa * 1e-7
    torch.testing.assert_close(
        matrix_to_axis_angle(axis_angle_to_matrix(tiny)), tiny, atol=1e-12, rtol=0
    )


def test_known_rotation_about_x():
    # Rx(90 deg) maps +y to +z (right-handed)
    r = axis_angle_to_matrix(torch.tensor([math.pi / 2, 0.0, 0.0]))
    torch.testing.assert_close(
        r @ torch.tensor([0.0, 1.0, 0.0]), torch.tensor([0.0, 0.0, 1.0]), atol=1e-6, rtol=0
    )
    torch.testing.assert_close(
        yaw_matrix(torch.tensor(0.3)), axis_angle_to_matrix(torch.tensor([0.0, 0.3, 0.0]))
    )


def test_rot6d_columns_and_round_trip():
    r = axis_angle_to_matrix(_random_axis_angle(200)).reshape(10, 20, 3, 3)
    d6 = matrix_to_rot6d(r)
    # OFFICIAL_B2F.md §1: (R00, R10, R20, R01, R11, R21)
    torch.testing.assert_close(d6[..., 1], r[..., 1, 0])
    torch.testing.assert_close(d6[..., 3], r[..., 0, 1])
    torch.testing.assert_close(rot6d_to_matrix(d6), r, atol=1e-12, rtol=0)
    noisy = d6 + 0.01 * torch.randn_like(d6)
    rr = rot6d_to_matrix(noisy)
    torch.testing.assert_close(torch.linalg.det(rr), torch.ones(10, 20, dtype=torch.float64))


def test_quaternion_round_trips():
    aa = _random_axis_angle(300)
    q = axis_angle_to_quaternion(aa)
    r = axis_angle_to_matrix(aa)
    torch.testing.assert_close(quaternion_to_matrix(q), r, atol=1e-12, rtol=0)
    torch.testing.assert_close(
        matrix_to_quaternion(r), q * torch.sign(q[:, :1]), atol=1e-10, rtol=0
    )
