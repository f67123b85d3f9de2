"""The real SMPL-X path on a tiny model file of the release schema, written by the test.

Every vertex is rigidly bound to one joint (weight 1), so linear blend skinning must reproduce
``b2f.motion.fk``'s joint transforms exactly: ``v = p_j + R_j (v_rest - J_j) + trans``.
"""

from __future__ import annotations

import numpy as np
import pytest

from b2f.motion.fk import forward_kinematics
from b2f.motion.skeleton import default_skeleton, load_model_skeleton
from render.smplx_mesh import SmplxModel

# SMPL-X kintree parents (55 joints: 22 body, jaw, 2 eyes, 2 x 15 finger joints), as in the
# smplx package's model files
SMPLX_PARENTS = np.array(
    [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 15, 15, 15]
    + [20, 25, 26, 20, 28, 29, 20, 31, 32, 20, 34, 35, 20, 37, 38]
    + [21, 40, 41, 21, 43, 44, 21, 46, 47, 21, 49, 50, 21, 52, 53]
)
OFFSETS = np.array([[0.01, 0.0, 0.0], [-0.01, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, -0.01, 0.0]])  # mean 0
N_SHAPE, N_EXPR = 300, 100


def _rest_joints() -> np.ndarray:
    base = default_skeleton()
    rest = np.zeros((55, 3))
    for j, _name in enumerate(base.names[:25]):
        rest[j] = base.rest_joints[j]
    for j in range(25, 55):  # fingers: a short chain beyond the wrist
        rest[j] = rest[SMPLX_PARENTS[j]] + (0.02 if j < 40 else -0.02, 0.0, 0.0)
    return rest


def write_tiny_model(path, seed: int = 0, posedirs_scale: float = 0.0):
    rng = np.random.default_rng(seed)
    rest = _rest_joints()
    v = (rest[:, None, :] + OFFSETS[None]).reshape(-1, 3)  # 4 vertices per joint
    owner = np.repeat(np.arange(55), 4)
    weights = np.zeros((220, 55))
    weights[np.arange(220), owner] = 1.0
    reg = np.zeros((55, 220))
    reg[owner, np.arange(220)] = 0.25  # joint = mean of its 4 vertices = rest joint
    faces = np.concatenate([np.array([[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]]) + 4 * j for j in range(55)])
    shapedirs = np.zeros((220, 3, N_SHAPE + N_EXPR))
    shapedirs[:, :, :N_SHAPE] = rng.normal(0, 1e-3, (220, 3, N_SHAPE))
    head_verts = np.nonzero(np.isin(owner, [15, 22]))[0]  # expression moves head and jaw vertices
    shapedirs[head_verts, :, N_SHAPE:] = rng.normal(0, 1e-3, (len(head_verts), 3, N_EXPR))
    posedirs = rng.normal(0, posedirs_scale, (220, 3, 54 * 9))
    kintree = np.stack([np.where(SMPLX_PARENTS < 0, 2**32 - 1, SMPLX_PARENTS), np.arange(55)]).astype(np.int64)
    np.savez(path, v_template=v, f=faces.astype(np.int32), J_regressor=reg, kintree_table=kintree,
             weights=weights, shapedirs=shapedirs, posedirs=posedirs)  # fmt: skip
    return v, owner, shapedirs, posedirs


def _pose(seed: int = 1):
    rng = np.random.default_rng(seed)
    return rng.normal(0, 0.3, 3), rng.normal(0, 0.3, (21, 3)), rng.normal(0, 0.5, 3), rng.normal(0, 0.2, 3)


def test_lbs_matches_forward_kinematics(tmp_path):
    path = tmp_path / "SMPLX_TINY.npz"
    v_rest, owner, _, _ = write_tiny_model(path)
    model = SmplxModel.load(path)
    assert model.exprdirs.shape == (220, 3, N_EXPR) and model.shapedirs.shape == (220, 3, N_SHAPE)
    root, body, trans, jaw = _pose()
    verts, joints, rots = model.forward(root, body, trans, np.zeros(50), jaw)
    skel = load_model_skeleton(path)
    fk = forward_kinematics(skel, root[None], body[None], trans[None], jaw_pose=jaw[None], dtype=__import__("torch").float64)
    p, r = fk.positions[0].numpy(), fk.rotations[0].numpy()
    np.testing.assert_allclose(joints, p, atol=1e-9)
    np.testing.assert_allclose(rots, r, atol=1e-9)
    expected = p[owner] + np.einsum("nab,nb->na", r[owner], v_rest - skel.rest_joints[owner])
    np.testing.assert_allclose(verts, expected, atol=1e-9)


def test_expression_and_pose_blendshapes(tmp_path):
    path = tmp_path / "SMPLX_TINY.npz"
    v_rest, owner, shapedirs, posedirs = write_tiny_model(path, posedirs_scale=1e-3)
    model = SmplxModel.load(path)
    zero3, zero21 = np.zeros(3), np.zeros((21, 3))
    # zero pose: pose blendshapes vanish (R - I = 0); expression adds exactly its directions
    expr = np.linspace(-2, 2, 50)
    verts, _, _ = model.forward(zero3, zero21, zero3, expr, zero3)
    np.testing.assert_allclose(verts, v_rest + shapedirs[:, :, N_SHAPE : N_SHAPE + 50] @ expr, atol=1e-12)
    moved = np.linalg.norm(verts - v_rest, axis=1) > 1e-9
    assert set(owner[moved]) <= {15, 22}  # only head and jaw vertices
    # the jaw rotates only the jaw's vertices, about the jaw joint
    jaw = np.array([0.4, 0.0, 0.0])
    verts_j, _, _ = model.forward(zero3, zero21, zero3, np.zeros(50), jaw)
    feat = np.zeros((54, 3, 3))
    feat[21] = __import__("scipy").spatial.transform.Rotation.from_rotvec(jaw).as_matrix() - np.eye(3)  # joint 22
    pose_offset = (feat.reshape(-1) @ posedirs.reshape(220 * 3, -1).T).reshape(220, 3)
    rj = feat[21] + np.eye(3)
    jaw_c = v_rest[owner == 22].mean(axis=0)
    v_posed = v_rest + pose_offset
    expected = v_posed.copy()
    expected[owner == 22] = (v_posed[owner == 22] - jaw_c) @ rj.T + jaw_c
    np.testing.assert_allclose(verts_j, expected, atol=1e-12)


def test_bad_model_files(tmp_path):
    with pytest.raises(FileNotFoundError):
        SmplxModel.load(tmp_path / "none.npz")
    np.savez(tmp_path / "bad.npz", v_template=np.zeros((4, 3)))
    with pytest.raises(ValueError, match="missing"):
        SmplxModel.load(tmp_path / "bad.npz")


@pytest.mark.requires_gl
def test_render_pair_with_the_smplx_mesh(tmp_path, gl_ok):

    from render.config import RenderConfig
    from render.motion import SideSpec, demo_body
    from render.stimulus import render_pair_frames

    path = tmp_path / "SMPLX_TINY.npz"
    write_tiny_model(path)
    t = 3
    body = demo_body(t)
    flame = np.zeros((t, 53), np.float32)
    cfg = RenderConfig(width=96, height=96, inset_size=32, inset_margin=4, label_size=12, smplx_model=path)
    frames = render_pair_frames(SideSpec(body, flame=flame), SideSpec(body, flame=flame), cfg)
    assert frames.shape == (t, 96, 192, 3)
    left = frames[:, 20:, 4:90]  # below the label, left of the divider
    background = np.array(cfg.background) * 255
    drawn = np.abs(left.astype(float) - background).sum(-1) > 60
    assert drawn.mean() > 0.002  # the tetrahedra of the tiny body are drawn
    with pytest.raises(ValueError, match="FLAME"):
        render_pair_frames(SideSpec(body, np.zeros((t, 51))), SideSpec(body, np.zeros((t, 51))), cfg)
