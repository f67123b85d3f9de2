"""Body (144) and face (53) features: conformance with the authors' pipeline and conventions."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from b2f.motion.face import from_official_order, join_face, split_face, to_official_order
from b2f.motion.features import (
    body_features,
    body_features_from_joints,
    face_features,
    joint_velocities,
)
from b2f.motion.motionx import MotionXClip
from b2f.motion.rotations import quaternion_to_matrix
from b2f.training.segments import random_crop_bounds, segment_starts


def test_reproduces_official_feature_pipeline(reference_dir):
    # reference README §3: joints -> 144 features via the authors' functions, atol 1e-5
    ref = torch.load(reference_dir / "b2f_feature_pipeline_conformance.pt", weights_only=True)
    inp = ref["inputs"]
    root_rot = quaternion_to_matrix(inp["root_quat_wxyz"].double())
    torch.testing.assert_close(
        joint_velocities(inp["global_positions"], inp["fps"]).float(),
        inp["global_velocities"],
        atol=1e-5,
        rtol=0,
    )
    feat = body_features_from_joints(
        inp["global_positions"], inp["global_rotmats"], root_rot, inp["root_trans"], fps=inp["fps"]
    )
    assert feat.shape == (40, 144) and feat.dtype == np.float32
    np.testing.assert_allclose(feat, ref["outputs"]["body_feature_144"].numpy(), atol=1e-5, rtol=0)
    loc = feat.reshape(40, 12, 12)
    np.testing.assert_allclose(
        loc[..., 3:9], ref["intermediates"]["local_rot6d"].numpy(), atol=1e-5
    )


def _walk_clip(yaw: float = 0.0, speed: float = 1.2, n: int = 40) -> MotionXClip:
    rng = np.random.default_rng(3)
    arr = np.zeros((n, 322), np.float32)
    arr[:, 3:66] = 0.2 * np.sin(
        np.arange(n)[:, None] / 5 + rng.uniform(0, 6, 63)
    )  # some body motion
    arr[:, 0:3] = [0.0, yaw, 0.0]
    fwd = np.array([np.sin(yaw), 0.0, np.cos(yaw)])
    arr[:, 309:312] = [0.3, 1.3, -0.7] + np.arange(n)[:, None] / 30.0 * speed * fwd
    return MotionXClip.from_array(arr)


def test_pure_root_yaw_leaves_features_unchanged():
    base = body_features(_walk_clip(yaw=0.0))
    for yaw in (0.7, -2.0, 3.0):
        np.testing.assert_allclose(body_features(_walk_clip(yaw=yaw)), base, atol=2e-5)


def test_walking_forward_gives_positive_forward_velocity():
    f = body_features(_walk_clip(yaw=1.1, speed=1.2)).reshape(-1, 12, 12)
    pelvis_vel = f[:, 0, 9:12]  # joint 0 (pelvis), velocity slot; character frame: +z forward
    np.testing.assert_allclose(pelvis_vel[:, 2], 1.2, atol=1e-4)
    np.testing.assert_allclose(pelvis_vel[:, [0, 1]], 0.0, atol=1e-4)
    # pelvis sits above the ground-projected origin
    np.testing.assert_allclose(f[:, 0, 0:3], [[0.0, 1.3 - 0.351, 0.0]] * len(f), atol=1e-3)


def test_face_features_order_and_clipping():
    arr = np.zeros((4, 322), np.float32)
    arr[:, 159:209] = np.linspace(-8, 8, 50)
    arr[:, 156:159] = [0.1, 0.2, 0.3]
    face = face_features(MotionXClip.from_array(arr))
    expr, jaw = split_face(face)
    assert face.shape == (4, 53) and expr.max() == 5.0 and expr.min() == -5.0
    np.testing.assert_array_equal(jaw[0], np.float32([0.1, 0.2, 0.3]))
    off = to_official_order(face)
    np.testing.assert_array_equal(off[:, :3], jaw)
    np.testing.assert_array_equal(from_official_order(off), face)
    t = torch.as_tensor(face)
    assert torch.equal(from_official_order(to_official_order(t)), t)
    assert torch.equal(join_face(*split_face(t)), t)


def test_segments_follow_the_code():
    # OFFICIAL_B2F.md §6.7: floor((N - 180) / 60) + 1 windows, hop 60
    assert segment_starts(179) == []
    assert segment_starts(180) == [0]  # kept (the code's strict '>' drops it)
    assert segment_starts(300) == [0, 60, 120]
    assert len(segment_starts(1000)) == (1000 - 180) // 60 + 1
    rng = np.random.default_rng(0)
    for _ in range(200):
        s, t = random_crop_bounds(rng)
        assert 60 <= t <= 90 and 0 <= s and s + t <= 180
    with pytest.raises(ValueError):
        random_crop_bounds(rng, t_min=100, t_max=90)
