"""The importer on real captured files (Bandai Namco fixtures in tests/data/bandai, the whole set in
../shared/mocap when present) and on CMU cgspeed-style units: heads that look where the actor
looks, units told without --units."""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np
import pytest

import b2f.mocap.synthetic_bvh as synthetic
from b2f.mocap import import_motion_info
from b2f.mocap.axes import UNITS
from b2f.mocap.checks import head_yaw_deg, median_head_yaw_deg
from b2f.mocap.synthetic_bvh import make_bvh
from b2f.motion.fk import clip_joints

DATA = Path(__file__).parent / "data" / "bandai"
SHARED_MOCAP = Path(__file__).resolve().parents[2] / "shared" / "mocap" / "bandai-dataset-1" / "data"
LOOKS_AHEAD = ("walk_", "run_", "bye_", "byebye_")


@pytest.mark.parametrize("name", ["dataset-1_walk_normal_002", "dataset-1_run_masculinity_001",
                                  "dataset-1_byebye_angry_001"])
def test_bandai_head_faces_where_the_pelvis_faces(name):
    clip, info = import_motion_info(DATA / f"{name}.bvh")
    assert info.convention == "bandai" and info.units == "cm"
    yaw = head_yaw_deg(clip)
    # before the twist was carried down the chain the head looked 95-117 deg to the side
    assert np.median(np.abs(yaw)) <= 20.0, np.median(np.abs(yaw))
    assert info.head_yaw_deg == pytest.approx(np.median(np.abs(yaw)), abs=0.01)
    # the neck-to-head bone points up (the head is upright, not lying along the spine's +X)
    j = clip_joints(clip).positions.numpy()
    from b2f.motion.skeleton import default_skeleton

    sk = default_skeleton()
    up = j[:, sk.index("head")] - j[:, sk.index("neck")]
    assert (up[:, 1] / np.linalg.norm(up, axis=1)).min() > 0.8


def test_bandai_body_is_upright_and_life_sized():
    clip, info = import_motion_info(DATA / "dataset-1_run_masculinity_001.bvh")
    from b2f.motion.skeleton import default_skeleton

    sk = default_skeleton()
    j = clip_joints(clip).positions.numpy()
    height = np.median(j[:, sk.index("head"), 1] - np.minimum(j[:, sk.index("left_foot"), 1], j[:, sk.index("right_foot"), 1]))
    assert 1.2 < height < 1.8
    travelled = np.linalg.norm(clip.trans[-1, [0, 2]] - clip.trans[0, [0, 2]])
    assert travelled > 1.0  # a run travels


@pytest.mark.skipif(not SHARED_MOCAP.is_dir() and not os.environ.get("B2F_REQUIRE_ALL"),
                    reason="../shared/mocap (Bandai Namco dataset 1) is not beside this checkout")
def test_every_shared_bandai_clip_imports_and_looks_ahead():
    assert SHARED_MOCAP.is_dir(), f"{SHARED_MOCAP} missing"
    files = sorted(SHARED_MOCAP.glob("*.bvh"))
    assert len(files) >= 170
    yaws = {}
    for f in files:
        clip, info = import_motion_info(f)  # default options: raises on any failure
        assert clip.n_frames > 0 and info.convention == "bandai"
        if any(k in f.name for k in LOOKS_AHEAD):
            yaws[f.name] = info.head_yaw_deg
    for key in LOOKS_AHEAD:
        v = [y for n, y in yaws.items() if key in n]
        assert len(v) >= 10 and np.median(v) <= 20.0, (key, np.median(v))


def test_cmu_cgspeed_units_are_told_without_units(tmp_path):
    made = make_bvh("cmu", rest="apose", fps=120, seconds=2.0, units="cgspeed")
    path = tmp_path / "cmu_cgspeed.bvh"
    path.write_text(made.text)
    clip, info = import_motion_info(path)
    assert info.units == "cgspeed" and info.units_m == pytest.approx(UNITS["cgspeed"])
    assert info.src_fps == 120 and clip.n_frames == 61
    # the imported pelvis travels as far as the actor's own (legs scaled to SMPL-X's)
    actor = made.positions[:, synthetic.COMPARE_JOINTS.index("pelvis")]
    ours = np.linalg.norm(clip.trans[-1, [0, 2]] - clip.trans[0, [0, 2]])
    theirs = np.linalg.norm(actor[-1, [0, 2]] - actor[0, [0, 2]]) * info.root_scale
    assert ours == pytest.approx(theirs, rel=0.05)
    assert median_head_yaw_deg(clip) <= 20.0


def test_unknown_units_fall_back_to_the_legs_with_a_warning(tmp_path, caplog, monkeypatch):
    # a scale no unit range knows: 7 file units per metre (ankle-to-head ~11.5 units)
    monkeypatch.setitem(synthetic.UNIT_SCALE, "odd", 7.0)
    path = tmp_path / "odd_units.bvh"
    path.write_text(make_bvh("cmu", rest="tpose", fps=30, seconds=1.0, units="odd").text)
    with caplog.at_level(logging.WARNING):
        clip, info = import_motion_info(path)
    assert info.units == "legs" and info.units_m == pytest.approx(1 / 7.0, rel=0.15)
    assert "cannot tell the units" in caplog.text and "odd_units.bvh" in caplog.text
    assert clip.n_frames == 31
    with pytest.raises(ValueError, match="odd_units.bvh: cannot tell the units"):
        from b2f.mocap.axes import detect_units

        detect_units(11.5, "auto", str(path))
