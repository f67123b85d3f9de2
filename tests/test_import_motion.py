"""``b2f import-motion``: BVH (every convention, rest pose, unit, up axis, rate) and AMASS -> Motion-X.

Every source is written by the test itself (``b2f.mocap.synthetic_bvh``: known rest pose, known
rotations, ground-truth joint positions from its own forward kinematics). The pose check compares
rotation- and translation-free quantities: the pairwise distances between pelvis, head, wrists and
ankles, each divided by its body's height (SMPL-X's proportions differ from the actor's, so the
error is not 0; the bound 4 % is the issue's).
"""

from __future__ import annotations

import logging

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from b2f.mocap import import_motion, import_motion_info
from b2f.mocap.synthetic_bvh import COMPARE_JOINTS, CUSTOM_MAP_TOML, make_bvh
from b2f.motion.fk import clip_joints
from b2f.motion.motionx import load_clip
from b2f.motion.skeleton import default_skeleton

MAX_POSE_ERROR = 0.04  # mean |d_src / h_src - d_smplx / h_smplx|, the 4 % of height

CASES = {
    "cmu_tpose_cm_y_120fps_restframe": dict(convention="cmu", fps=120, rest_frame=True),
    "cmu_apose_m_z_120fps": dict(convention="cmu", rest="apose", units="m", up="z", fps=120),
    "bandai_tpose_cm_y_30fps": dict(convention="bandai"),
    "bandai_apose_m_z_30fps": dict(convention="bandai", rest="apose", units="m", up="z"),
    "mixamo_apose_cm_y_30fps": dict(convention="mixamo", rest="apose"),
    "mixamo_armsforward_m_y_120fps": dict(convention="mixamo", rest="forward", units="m", fps=120),
    "secondlife_tpose_inch_y_30fps": dict(convention="secondlife", units="inch"),
    "secondlife_apose_cm_z_120fps_facing_back": dict(convention="secondlife", rest="apose", up="z", fps=120, yaw=3.0),
    "custom_toml_tpose_cm_y_30fps": dict(convention="custom"),
}


def _pairwise(p: np.ndarray) -> np.ndarray:
    i, j = np.triu_indices(p.shape[1], 1)
    return np.linalg.norm(p[:, i] - p[:, j], axis=-1)  # (T, 15)


def pose_error(clip, source_positions: np.ndarray, source_height: float) -> float:
    """Mean height-normalised pairwise-distance error between the clip's FK and the source."""
    sk = default_skeleton()
    ours = clip_joints(clip, sk).positions.double().numpy()[:, sk.indices(COMPARE_JOINTS)]
    height = sk.rest_joints[sk.index("head"), 1] - sk.rest_joints[sk.index("left_ankle"), 1]
    n = min(len(ours), len(source_positions))
    assert n >= len(ours) - 1
    return float(np.abs(_pairwise(ours[:n]) / height - _pairwise(source_positions[:n]) / source_height).mean())


@pytest.mark.parametrize("case", list(CASES))
def test_bvh_pose_matches_source(case, tmp_path, caplog):
    kw = CASES[case]
    synth = make_bvh(seed=len(case), **kw)
    src = tmp_path / f"{case}.bvh"
    src.write_text(synth.text)
    skeleton = "auto"
    if kw["convention"] == "custom":
        skeleton = str(tmp_path / "map.toml")
        (tmp_path / "map.toml").write_text(CUSTOM_MAP_TOML)
    with caplog.at_level(logging.INFO, logger="b2f.mocap"):
        clip, info = import_motion_info(src, skeleton=skeleton)
    assert info.convention == (kw["convention"] if skeleton == "auto" else skeleton)
    assert info.up == kw.get("up", "y")
    assert info.units_m == pytest.approx({"cm": 0.01, "m": 1.0, "inch": 0.0254}[kw.get("units", "cm")])
    assert clip.fps == 30 and clip.to_array().shape[1] == 322
    step = round(synth.fps / 30)
    assert clip.n_frames == len(synth.positions[::step])
    assert info.dropped_rest_frame == kw.get("rest_frame", False)
    if info.dropped_rest_frame:
        assert "calibration T-pose" in caplog.text and "dropped" in caplog.text
    err = pose_error(clip, synth.positions[::step], synth.height)
    print(f"pose error {case}: {100 * err:.2f} % of height")
    assert err <= MAX_POSE_ERROR
    # hands at rest, face zero, no NaN
    assert not clip.pose_hand.any() and not clip.face_expr.any() and not clip.pose_jaw.any()


def test_feet_stay_on_the_ground_and_strides_scale(tmp_path):
    synth = make_bvh("cmu", seconds=3.0)
    (tmp_path / "walk.bvh").write_text(synth.text)
    clip, info = import_motion_info(tmp_path / "walk.bvh")
    sk = default_skeleton()
    pos = clip_joints(clip, sk).positions.numpy()
    feet = pos[:, sk.indices(("left_ankle", "right_ankle"))]
    lowest = feet[..., 1].min(axis=1)  # (T,)
    # the source's lowest foot joint (ankles: truth columns 4, 5), scaled by the leg ratio
    source_lowest = synth.positions[:, 4:6, 1].min(axis=1) * info.root_scale
    assert np.percentile(lowest, 10) == pytest.approx(np.percentile(source_lowest, 10), abs=0.03)
    # foot contact: the lowest foot height varies as little as the source's does
    assert lowest.std() == pytest.approx(source_lowest.std(), abs=0.02)
    # the pelvis travels the source's distance times the leg ratio
    travelled = clip.trans[-1, 2] - clip.trans[0, 2]
    assert travelled == pytest.approx((synth.positions[-1, 0, 2] - synth.positions[0, 0, 2]) * info.root_scale, rel=1e-3)


def test_start_end_cut_the_source(tmp_path):
    synth = make_bvh("mixamo", fps=120, seconds=2.0)
    (tmp_path / "m.bvh").write_text(synth.text)
    whole = import_motion(tmp_path / "m.bvh")
    part = import_motion(tmp_path / "m.bvh", start=0.5, end=1.5)
    assert part.n_frames == 31
    np.testing.assert_allclose(part.pose_body, whole.pose_body[15:46], atol=1e-5)


def test_resampling_120_to_30_matches_direct_30(tmp_path):
    a = make_bvh("cmu", fps=120)
    b = make_bvh("cmu", fps=30)
    (tmp_path / "a.bvh").write_text(a.text)
    (tmp_path / "b.bvh").write_text(b.text)
    ca, cb = import_motion(tmp_path / "a.bvh"), import_motion(tmp_path / "b.bvh")
    assert ca.n_frames == cb.n_frames
    ra = Rotation.from_rotvec(ca.pose_body.reshape(-1, 3))
    rb = Rotation.from_rotvec(cb.pose_body.reshape(-1, 3))
    assert (ra.inv() * rb).magnitude().max() < 1e-4


# ---------------------------------------------------------------------------------------------
# AMASS


def _amass_file(path, width: int, fps: float, seconds: float = 2.0, key: str = "mocap_frame_rate"):
    """A z-up AMASS-layout .npz and the ground-truth positions (y up) at 30 fps."""
    n = int(round(seconds * fps)) + 1
    t = np.arange(n) / fps
    rng = np.random.default_rng(width)
    poses = np.zeros((n, width))
    body = 0.4 * np.sin(2 * np.pi * rng.uniform(0.2, 1.0, 63) * t[:, None] + rng.uniform(0, 6, 63))
    poses[:, 3:66] = body
    # z up: the body's +y points along world +z, plus a turn about the vertical
    yaw = 0.4 * np.sin(2 * np.pi * 0.2 * t)
    root = Rotation.from_rotvec(np.stack([np.zeros(n), np.zeros(n), yaw], 1)) * Rotation.from_rotvec([np.pi / 2, 0, 0])
    poses[:, :3] = root.as_rotvec()
    trans = np.stack([0.8 * t, 0.1 * np.sin(t), 0.9 + 0.02 * np.sin(5 * t)], 1)
    np.savez(path, poses=poses, trans=trans, betas=rng.normal(0, 1, 16), gender=np.array("female"),
             **{key: np.array(fps)})
    # ground truth: FK on the default skeleton in z up, turned to y up
    sk = default_skeleton()
    from b2f.motion.fk import forward_kinematics

    pos = forward_kinematics(sk, poses[:, :3], poses[:, 3:66], trans, dtype=__import__("torch").float64).positions.numpy()
    u = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])
    pos = pos[:, sk.indices(COMPARE_JOINTS)] @ u.T
    step = round(fps / 30)
    height = sk.rest_joints[sk.index("head"), 1] - sk.rest_joints[sk.index("left_ankle"), 1]
    return pos[::step], height, poses, trans


@pytest.mark.parametrize("width,fps,key", [(156, 120.0, "mocap_framerate"), (165, 60.0, "mocap_frame_rate")])
def test_amass_pose_matches_source(tmp_path, width, fps, key):
    src = tmp_path / f"amass_{width}.npz"
    truth, height, poses, trans = _amass_file(src, width, fps, key=key)
    clip, info = import_motion_info(src)
    assert info.kind == "amass" and info.up == "z" and clip.fps == 30
    assert clip.n_frames == len(truth)
    err = pose_error(clip, truth, height)
    print(f"pose error amass_{width}_{fps:g}fps: {100 * err:.3f} % of height")
    assert err <= 0.005  # same skeleton: only the resampling differs
    # y up now: the pelvis height is the source's z (+ the rest pelvis offset convention)
    sk = default_skeleton()
    pelvis = clip_joints(clip, sk).positions.numpy()[:, 0]
    np.testing.assert_allclose(pelvis[:, 1], truth[:, 0, 1], atol=1e-4)
    if width == 165:
        assert np.abs(clip.betas[0]).sum() > 0  # SMPL-X shape kept
    else:
        assert not clip.betas.any()  # SMPL-H shape is not SMPL-X's


# ---------------------------------------------------------------------------------------------
# load_any_clip


def test_load_any_clip_caches_imports_by_content(tmp_path):
    from b2f.mocap import load_any_clip
    from b2f.motion.motionx import save_clip

    synth = make_bvh("cmu")
    a = tmp_path / "a.bvh"
    a.write_text(synth.text)
    cache = tmp_path / "cache"
    first = load_any_clip(a, cache_dir=cache)
    entries = sorted(p.name for p in cache.iterdir())
    assert len(entries) == 2 and entries[0].endswith(".json") and entries[1].endswith(".npy")
    b = tmp_path / "renamed.bvh"  # same content, other name: a cache hit
    b.write_bytes(a.read_bytes())
    second = load_any_clip(b, cache_dir=cache)
    assert second.name == "renamed" and second.path == b
    np.testing.assert_array_equal(first.to_array(), second.to_array())
    assert len(list(cache.iterdir())) == 2
    # Motion-X files pass straight through, AMASS .npz is detected by its keys
    npy = save_clip(first, tmp_path / "clip.npy")
    np.testing.assert_array_equal(load_any_clip(npy, cache_dir=cache).to_array(), first.to_array())
    _amass_file(tmp_path / "am.npz", 156, 30.0)
    assert load_any_clip(tmp_path / "am.npz", cache_dir=cache).n_frames == 61
    assert len(list(cache.iterdir())) == 4
    with pytest.raises(FileNotFoundError, match="missing.bvh"):
        load_any_clip(tmp_path / "missing.bvh", cache_dir=cache)


def test_written_clip_loads_as_motionx(tmp_path):
    from b2f.mocap.cli import main

    synth = make_bvh("bandai")
    (tmp_path / "b.bvh").write_text(synth.text)
    out = tmp_path / "out" / "clip.npy"
    assert main([str(tmp_path / "b.bvh"), "--out", str(out), "--skeleton", "bandai", "--units", "cm", "--up", "y"]) == 0
    clip = load_clip(out)
    assert clip.to_array().shape == (61, 322)
    assert [p.name for p in out.parent.iterdir()] == ["clip.npy"]  # no temporary left behind
