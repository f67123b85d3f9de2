"""Imports a participant sees (issue 37): a leading calibration T-/A-pose found by the pose and
dropped (``--keep-first-frame`` keeps it), a toeless Second Life rig's feet pointing where the
source's feet point, and the import contact sheet's joint sides on every rig the importer accepts.

Every BVH is written by :mod:`b2f.mocap.synthetic_bvh` (its own forward kinematics give the truth).
"""

from __future__ import annotations

import importlib.util
import logging
from pathlib import Path

import numpy as np
import pytest

from b2f.mocap import import_motion_info
from b2f.mocap.bvh_reader import read_bvh
from b2f.mocap.cli import main as import_main
from b2f.mocap.conventions import resolve_joint_map
from b2f.mocap.source import rest_frame_first
from b2f.mocap.synthetic_bvh import CUSTOM_MAP_TOML, make_bvh
from b2f.motion.fk import clip_joints
from b2f.motion.motionx import load_clip
from b2f.motion.skeleton import default_skeleton

#: the issue's bound on a Second Life rig's foot twist (degrees)
MAX_FOOT_YAW_DEG = 3.0


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / f"{name}.bvh"
    path.write_text(text)
    return path


def test_cmu_style_calibration_tpose_is_dropped_by_its_pose(tmp_path, caplog):
    # CMU-style: frame 0 a T-pose with the pelvis turned 17 deg, in a file whose rest is an A-pose
    # (shoulder channels +-45 deg): its rotations are not zero, so the old test misses it
    synth = make_bvh("cmu", rest="apose", fps=30, calibration="tpose", seed=4)
    path = _write(tmp_path, "cmu_calib", synth.text)
    assert not rest_frame_first(read_bvh(path))
    with caplog.at_level(logging.INFO, logger="b2f.mocap"):
        clip, info = import_motion_info(path)
    assert info.dropped_frames == 1 and info.dropped_rest_frame
    note = [r.getMessage() for r in caplog.records if "dropped" in r.getMessage()]
    assert len(note) == 1 and "T-pose" in note[0] and "--keep-first-frame" in note[0]
    plain = _write(tmp_path, "cmu_plain", make_bvh("cmu", rest="apose", fps=30, seed=4).text)
    ref, ref_info = import_motion_info(plain)
    assert ref_info.dropped_frames == 0
    assert clip.n_frames == ref.n_frames == len(synth.positions)
    np.testing.assert_allclose(clip.body_pose, ref.body_pose, atol=1e-4)  # the motion itself is untouched
    kept = import_main([str(path), "--out", str(tmp_path / "kept.npy"), "--keep-first-frame"])
    assert kept == 0 and load_clip(tmp_path / "kept.npy").n_frames == clip.n_frames + 1


@pytest.mark.parametrize("convention", ["cmu", "bandai", "mixamo", "secondlife"])
def test_apose_calibration_dropped_and_plain_clips_kept(tmp_path, convention):
    calib = _write(tmp_path, "a", make_bvh(convention, fps=30, calibration="apose", seed=2).text)
    plain = _write(tmp_path, "p", make_bvh(convention, rest="apose", fps=30, seed=2).text)
    assert import_motion_info(calib)[1].dropped_frames == 1
    assert import_motion_info(plain)[1].dropped_frames == 0  # a walk-and-wave is no calibration pose


def _foot_yaw_deg(clip, truth: dict[str, np.ndarray]) -> list[float]:
    """Per foot, the median over frames of the yaw (degrees) between the imported SMPL-X foot
    (ankle -> toe joint) and the source actor's (ankle -> toe)."""
    sk = default_skeleton()
    pos = clip_joints(clip, sk).positions.double().numpy()
    out = []
    for side in ("left", "right"):
        ours = pos[:, sk.index(f"{side}_foot")] - pos[:, sk.index(f"{side}_ankle")]
        theirs = truth[f"{side}_foot"] - truth[f"{side}_ankle"]
        yaw = np.degrees(np.arctan2(ours[:, 0], ours[:, 2]) - np.arctan2(theirs[:, 0], theirs[:, 2]))
        out.append(float(np.median((yaw + 180.0) % 360.0 - 180.0)))
    return out


@pytest.mark.parametrize("convention", ["secondlife", "bandai"])
def test_feet_point_where_the_source_feet_point(tmp_path, convention, monkeypatch):
    # Second Life's lFoot has no toe joint, only an End Site; Bandai has Toes_L/R (the anchor)
    synth = make_bvh(convention, fps=30, seed=1)
    path = _write(tmp_path, convention, synth.text)
    yaw = _foot_yaw_deg(import_motion_info(path)[0], synth.joints)
    print(f"{convention} foot yaw vs source: left {yaw[0]:+.2f}, right {yaw[1]:+.2f} deg")
    assert max(abs(y) for y in yaw) <= MAX_FOOT_YAW_DEG
    if convention == "secondlife":  # the End Site is what fixes it: without it the feet twist
        import b2f.mocap.retarget as retarget

        monkeypatch.setattr(retarget, "END_SITE_MIN_COS", 2.0)  # no End Site is ever used
        before = _foot_yaw_deg(import_motion_info(path)[0], synth.joints)
        assert max(abs(y) for y in before) > 5 * MAX_FOOT_YAW_DEG


def _sheet_module():
    path = Path(__file__).resolve().parents[1] / "scripts" / "make_import_sheet.py"
    spec = importlib.util.spec_from_file_location("make_import_sheet", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("convention", ["cmu", "bandai", "mixamo", "secondlife", "custom"])
def test_import_sheet_sides_and_hips_on_every_rig(tmp_path, convention):
    sheet = _sheet_module()
    path = _write(tmp_path, convention, make_bvh(convention, fps=30, seconds=0.5).text)
    skeleton = "auto"
    if convention == "custom":
        skeleton = str(tmp_path / "map.toml")
        Path(skeleton).write_text(CUSTOM_MAP_TOML)
    bvh = read_bvh(path)
    jm = resolve_joint_map(bvh.names, skeleton, str(path))
    sides = sheet._joint_sides(bvh.parents, jm)
    left, right = sheet._hips(jm)
    assert sides[left] == "left" and sides[right] == "right"
    names = {n: s for n, s in zip(bvh.names, sides, strict=True)}
    assert sum(s == "left" for s in sides) == sum(s == "right" for s in sides) >= 7  # leg + arm chains
    assert names[bvh.names[int(jm.source[0])]] == ""  # the pelvis is centre
    pos = np.zeros((3, len(bvh.names), 3))
    pos[:, left, 0], pos[:, right, 0] = 1.0, -1.0  # hips along x: already facing +z
    np.testing.assert_allclose(sheet._facing_rotations(pos, left, right), np.broadcast_to(np.eye(3), (3, 3, 3)), atol=1e-12)
