"""Skeleton (default and user model files) and forward kinematics."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import torch

from b2f.motion.fk import clip_joints, forward_kinematics
from b2f.motion.motionx import MotionXClip
from b2f.motion.skeleton import (
    FEATURE_JOINTS,
    SMPLX_JOINT_NAMES,
    default_skeleton,
    load_model_skeleton,
)


def test_default_skeleton_tree_and_proportions():
    sk = default_skeleton()
    assert (
        sk.names[:22] == SMPLX_JOINT_NAMES[:22]
        and "jaw" in sk.names
        and "left_eye_smplhf" in sk.names
    )
    # SMPL kintree of the 22 body joints (smplx package / SMPL paper)
    assert sk.parents[:22].tolist() == [
        -1,
        0,
        0,
        0,
        1,
        2,
        3,
        4,
        5,
        6,
        7,
        8,
        9,
        9,
        9,
        12,
        13,
        14,
        16,
        17,
        18,
        19,
    ]
    assert len(FEATURE_JOINTS) == 12 and FEATURE_JOINTS[8:] == ("left_wrist", "right_wrist") * 2
    r = sk.rest_joints
    # y up, left on +x, height foot->head joint about 1.5 m (head joint sits below the crown)
    assert r[sk.index("head"), 1] - r[sk.index("left_foot"), 1] == pytest.approx(1.54, abs=0.05)
    assert r[sk.index("left_wrist"), 0] > 0.6 > -0.6 > r[sk.index("right_wrist"), 0]


def test_zero_pose_reproduces_rest_skeleton():
    sk = default_skeleton()
    trans = torch.tensor([[0.5, 1.0, -2.0], [0.0, 0.0, 0.0]])
    fk = forward_kinematics(
        sk, torch.zeros(2, 3), torch.zeros(2, 21, 3), trans, jaw_pose=torch.zeros(2, 3)
    )
    expected = torch.as_tensor(sk.rest_joints, dtype=torch.float32)[None] + trans[:, None]
    torch.testing.assert_close(fk.positions, expected, atol=1e-6, rtol=0)
    torch.testing.assert_close(
        fk.rotations, torch.eye(3).expand(2, sk.n_joints, 3, 3), atol=1e-7, rtol=0
    )


def test_known_pose_knee_bend_and_root_yaw():
    sk = default_skeleton()
    body = np.zeros((21, 3))
    body[sk.index("left_knee") - 1, 0] = np.pi / 2  # +x at the knee bends the shank backwards
    fk = forward_kinematics(sk, np.zeros(3), body, np.zeros(3))
    p = fk.positions.numpy()
    knee, ankle = p[sk.index("left_knee")], p[sk.index("left_ankle")]
    shank = sk.rest_joints[sk.index("left_ankle")] - sk.rest_joints[sk.index("left_knee")]
    # rotating (dx, dy, dz) by +90 deg about x gives (dx, -dz, dy)
    np.testing.assert_allclose(ankle - knee, [shank[0], -shank[2], shank[1]], atol=1e-6)
    # a root yaw of +90 deg turns the body about the pelvis: left hip (+x) goes to -z
    fk = forward_kinematics(sk, np.array([0.0, np.pi / 2, 0.0]), np.zeros((21, 3)), np.zeros(3))
    off = fk.positions[sk.index("left_hip")] - fk.positions[0]
    rest_off = sk.rest_joints[sk.index("left_hip")] - sk.rest_joints[0]
    np.testing.assert_allclose(off.numpy(), [rest_off[2], rest_off[1], -rest_off[0]], atol=1e-6)


def test_batched_leading_dims_and_clip_joints():
    sk = default_skeleton()
    rng = np.random.default_rng(0)
    ro, bp, tr = (
        rng.normal(size=(2, 5, 3)) * 0.3,
        rng.normal(size=(2, 5, 21, 3)) * 0.3,
        rng.normal(size=(2, 5, 3)),
    )
    fk = forward_kinematics(sk, ro, bp, tr)
    assert fk.positions.shape == (2, 5, sk.n_joints, 3) and fk.rotations.shape == (
        2,
        5,
        sk.n_joints,
        3,
        3,
    )
    one = forward_kinematics(sk, ro[1, 3], bp[1, 3], tr[1, 3])
    torch.testing.assert_close(fk.positions[1, 3], one.positions)
    arr = np.zeros((5, 322), np.float32)
    arr[:, 3:66] = bp[0].reshape(5, 63)
    out = clip_joints(MotionXClip.from_array(arr))
    torch.testing.assert_close(
        out.positions, forward_kinematics(sk, np.zeros((5, 3)), bp[0], np.zeros((5, 3))).positions
    )


def _tiny_model(n_joints: int, rng: np.random.Generator) -> dict:
    """A model dict with the SMPL-family schema (v_template, J_regressor, kintree_table)."""
    v = rng.normal(size=(40, 3))
    reg = rng.random((n_joints, 40))
    reg /= reg.sum(1, keepdims=True)
    parents = [-1] + [int(rng.integers(0, i)) for i in range(1, n_joints)]
    kin = np.array([parents, list(range(n_joints))], dtype=np.int64)
    kin[0, 0] = 2**32 - 1  # as stored in the official .pkl/.npz files
    return {
        "v_template": v,
        "J_regressor": reg,
        "kintree_table": kin,
        "f": np.zeros((1, 3), np.int64),
    }


@pytest.mark.parametrize(("suffix", "n_joints"), [(".npz", 52), (".pkl", 55)])
def test_model_file_skeleton(tmp_path, suffix, n_joints):
    m = _tiny_model(n_joints, np.random.default_rng(n_joints))
    p = tmp_path / f"model{suffix}"
    if suffix == ".npz":
        np.savez(p, **m)
    else:
        with p.open("wb") as fh:
            pickle.dump(m, fh)
    sk = load_model_skeleton(p)
    np.testing.assert_allclose(sk.rest_joints, m["J_regressor"] @ m["v_template"])
    assert sk.parents[0] == -1 and sk.parents[1:].tolist() == m["kintree_table"][0, 1:].tolist()
    assert sk.names[20:22] == ("left_wrist", "right_wrist")
    assert ("jaw" in sk.names) == (n_joints == 55)
    fk = forward_kinematics(sk, np.zeros(3), np.zeros((21, 3)), np.zeros(3))
    np.testing.assert_allclose(fk.positions.numpy(), sk.rest_joints, atol=1e-5)


def test_bad_model_files(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_model_skeleton(tmp_path / "none.npz")
    np.savez(tmp_path / "x.npz", v_template=np.zeros((4, 3)))
    with pytest.raises(ValueError, match="missing J_regressor"):
        load_model_skeleton(tmp_path / "x.npz")
    (tmp_path / "y.pkl").write_bytes(b"garbage")
    with pytest.raises(ValueError, match="unreadable"):
        load_model_skeleton(tmp_path / "y.pkl")
