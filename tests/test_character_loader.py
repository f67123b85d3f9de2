"""Characters from glTF 2.0 / GLB / VRM: loader, skinning, morphs by name, mapping, retargeting,
``b2f character check`` / ``pose`` and one-line errors for each bad input (no GL needed)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from b2f.arkit.names import ARKIT_INDEX, ARKIT_NAMES
from render.character.mapping import load_mapping, map_face
from render.character.model import load_character
from render.character.rig import load_rig
from render.character.skinning import Skinner, skin_transforms
from render.character.synthetic import HumanoidSpec, write_humanoid
from render.character.validate import pose_errors
from render.motion import demo_body
from tests.character_support import BAD_KINDS, RPM, SHARED_MOCAP, bad_file, two_joint_gltf


@pytest.fixture(scope="module")
def chars(tmp_path_factory):
    d = tmp_path_factory.mktemp("chars")
    return {
        "glb": write_humanoid(d / "t.glb"),
        "gltf": write_humanoid(d / "t.gltf", HumanoidSpec(names="mixamorig", a_pose=True, bone_axes=True, armature_scale=0.01)),
        "vrm0": write_humanoid(d / "t0.vrm", HumanoidSpec(vrm="0", names="anonymous")),
        "vrm1": write_humanoid(d / "t1.vrm", HumanoidSpec(vrm="1", names="anonymous", a_pose=True, bone_axes=True)),
    }


def test_loader_reads_mesh_skin_morphs_and_texture(chars):
    c = load_character(chars["glb"])
    assert c.n_joints == 24 and c.n_morphs == 52 and c.has_texture
    assert abs(c.height_m - 1.766) < 0.01
    assert np.allclose(np.asarray(c.weights.sum(axis=1)).ravel(), 1.0)
    head = c.vertices[c.mesh_ranges["Head"]]
    cols = c.colors[c.mesh_ranges["Head"]]
    assert cols[:, 0].max() - cols[:, 0].min() > 0.3  # texture sampled: skin, hair, lips differ
    assert head[:, 1].min() > 1.5
    # the .gltf (+ .bin) in A-pose with rotated bone axes in centimetres bakes to the same metres
    g = load_character(chars["gltf"])
    assert g.n_vertices == c.n_vertices and abs(g.height_m - c.height_m) < 0.01
    legs = [c.joint_names.index(n) for n in ("LeftUpLeg", "LeftLeg", "LeftFoot")]
    assert np.allclose(g.joint_rest[legs], c.joint_rest[legs], atol=1e-5)


def test_skinning_matches_a_hand_computed_pose(tmp_path):
    c = load_character(two_joint_gltf(tmp_path / "two.gltf"))
    assert c.joint_names == ("Hips", "Spine") and c.morph_names == ("lift",)
    rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90 deg about z
    rot = np.stack([np.eye(3), rz])
    pos = np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # joint 1 turns in place
    s = Skinner(c)
    v, _ = s(skin_transforms(rot, pos, c.joint_rest))
    # A (0,2,0) about (0,1,0) -> (-1,1,0); B half-bound -> mean of (1,1,0) and (0,2,0); C stays
    assert np.allclose(v, [[-1, 1, 0], [0.5, 1.5, 0], [0, 0.5, 0]], atol=1e-6)
    v, _ = s(skin_transforms(rot, pos, c.joint_rest), np.array([1.0]))
    assert np.allclose(v[0], [-1, 1.1, 0], atol=1e-6)  # the morph is applied before skinning


def test_morphs_by_name_and_arkit_matching(chars, tmp_path):
    for key in ("glb", "vrm0", "vrm1"):
        rig = load_rig(chars[key])
        assert rig.face.missing == [] and len(rig.face.found) == 52, key
    vrm0 = load_rig(chars["vrm0"])
    assert vrm0.face.sources["jawOpen"] == "expression:JawOpen"  # perfect-sync groups, any case
    rig = load_rig(chars["glb"])
    w = np.zeros(51, np.float32)
    w[ARKIT_INDEX["jawOpen"]] = 1.0
    morph = w @ rig.face.matrix
    assert morph[rig.character.morph_names.index("jawOpen")] == 1.0 and morph.sum() == 1.0
    rest, _ = rig.skinner.morphed(None)
    opened, _ = rig.skinner.morphed(morph)
    moved = np.linalg.norm(opened - rest, axis=1)
    assert moved.max() > 0.02 and opened[moved.argmax(), 1] < rest[moved.argmax(), 1]  # the jaw drops
    # a mapping TOML can point an ARKit name at another morph; unknown morphs are refused
    m = tmp_path / "m.toml"
    m.write_text('[morphs]\njawOpen = "mouthFunnel"\n')
    face = map_face(rig.character, load_mapping(m))
    assert face.sources["jawOpen"] == "morph:mouthFunnel"
    m.write_text('[morphs]\njawOpen = "MouthOpenWide"\n')
    with pytest.raises(ValueError, match="MouthOpenWide"):
        map_face(rig.character, load_mapping(m))


def test_skeleton_mapping_conventions_and_toml(chars, tmp_path):
    assert load_rig(chars["glb"]).skeleton.convention == "mixamo"
    assert load_rig(chars["gltf"]).skeleton.named(load_character(chars["gltf"]))["left_elbow"] == "mixamorig:LeftForeArm"
    for key in ("vrm0", "vrm1"):
        rig = load_rig(chars[key])
        assert rig.skeleton.convention == "vrm" and min(rig.skeleton.eyes) >= 0
        assert len(rig.skeleton.named(rig.character)) == 22
    anon = write_humanoid(tmp_path / "anon.glb", HumanoidSpec(names="anonymous", detail=0.3))
    with pytest.raises(ValueError, match="cannot be mapped.*pelvis"):
        load_rig(anon)
    from b2f.motion.skeleton import BODY_JOINT_NAMES

    lines = ["[joints]"] + [f'{n} = "bone_{k:02d}"' for k, n in enumerate(BODY_JOINT_NAMES)]
    lines += ["[eyes]", 'left = "bone_22"', 'right = "bone_23"']
    (tmp_path / "anon.mapping.toml").write_text("\n".join(lines) + "\n")  # found beside the file
    rig = load_rig(anon)
    assert rig.skeleton.named(rig.character)["head"] == "bone_15"
    assert [rig.character.joint_names[j] for j in rig.skeleton.eyes] == ["bone_22", "bone_23"]
    assert "+" in rig.key  # the mapping's hash is part of the character's key


@pytest.mark.parametrize("key", ["glb", "gltf", "vrm0", "vrm1"])
def test_retarget_through_both_rest_poses_is_exact_on_smplx_proportions(chars, key):
    # T- or A-pose, any bone axes, centimetres, -z facing: the character's joints land where the
    # toolkit's FK puts SMPL-X's (same proportions by construction)
    b = demo_body(40)
    e = pose_errors(load_rig(chars[key]), b.root_orient, b.body_pose, b.trans)
    assert e["fk_max"] < 1e-3 and e["fk_bone_lengths_max"] < 1e-3, e


def test_eyes_follow_eye_look(chars):
    from render.character.pose import pose_character

    rig = load_rig(chars["glb"])
    b = demo_body(2)
    a = np.zeros((2, 51), np.float32)
    a[1, ARKIT_INDEX["eyeLookOutLeft"]] = 1.0
    a[1, ARKIT_INDEX["eyeLookInRight"]] = 1.0
    p = pose_character(rig.character, rig.skeleton, b.root_orient[[0, 0]], b.body_pose[[0, 0]], b.trans[[0, 0]], arkit=a)
    left = rig.skeleton.eyes[0]
    head = rig.head_joint
    fwd = p.rotations[:, left] @ np.array([0, 0, 1.0])
    head_fwd = p.rotations[:, head] @ np.array([0, 0, 1.0])
    assert np.allclose(fwd[0], head_fwd[0])
    assert np.degrees(np.arccos(np.clip(fwd[1] @ head_fwd[1], -1, 1))) == pytest.approx(30.0, abs=0.5)


@pytest.mark.skipif(not RPM.is_file(), reason=f"the real export is not here ({RPM}: shared/characters absent)")
def test_real_export_loads_maps_and_reports_missing_arkit():
    rig = load_rig(RPM)
    c = rig.character
    assert rig.skeleton.convention == "mixamo" and len(rig.skeleton.named(c)) == 22
    assert rig.face.found == [] and rig.face.missing == list(ARKIT_NAMES)
    assert 1.7 < c.height_m < 1.95 and c.n_morphs == 60 and c.has_texture
    assert rig.skeleton.eyes == (c.joint_names.index("LeftEye"), c.joint_names.index("RightEye"))


@pytest.mark.slow
@pytest.mark.skipif(not (RPM.is_file() and SHARED_MOCAP.is_dir()), reason="shared/characters or shared/mocap absent")
def test_real_export_on_real_clips_within_five_percent_of_height():
    from b2f.mocap import import_motion
    from render.motion import BodyMotion

    rig = load_rig(RPM)
    files = sorted(SHARED_MOCAP.glob("*.bvh"))[::30][:5]
    assert files
    for f in files:
        b = BodyMotion.from_clip(import_motion(f))
        e = pose_errors(rig, b.root_orient, b.body_pose, b.trans)
        assert e["fk_mean"] <= 5.0 and e["fk_bone_lengths_mean"] <= 5.0, (f.name, e)


def _cli(argv, capsys):
    from toolkit.cli import main

    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize("kind", BAD_KINDS)
def test_each_bad_input_gets_one_line_naming_the_file(kind, tmp_path, capsys):
    path, word = bad_file(kind, tmp_path)
    code, _, err = _cli(["character", "check", str(path)], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and word in lines[0], err


def test_check_json_has_the_pinned_keys(chars, tmp_path, capsys):
    out = tmp_path / "check.json"
    code, text, _ = _cli(["character", "check", str(chars["vrm1"]), "--json", str(out)], capsys)
    assert code == 0 and "22/22 SMPL-X body joints mapped" in text
    rep = json.loads(out.read_text())
    assert {"arkit_found", "arkit_missing", "joints_mapped", "height_m"} <= set(rep)
    assert len(rep["arkit_found"]) == 52 and rep["arkit_missing"] == [] and rep["format"] == "vrm 1.0"
    assert rep["joints_mapped"]["pelvis"] == "bone_00" and rep["height_m"] == pytest.approx(1.766, abs=0.01)


def test_pose_command_writes_joint_tracks_by_smplx_name(chars, tmp_path, capsys):
    clip = _demo_clip(tmp_path)
    out = tmp_path / "pose.npz"
    code, _, _ = _cli(["character", "pose", str(chars["glb"]), "--body", str(clip), "--out", str(out)], capsys)
    assert code == 0
    with np.load(out) as z:
        assert z["head"].shape == (40, 3) and z["pelvis"].dtype == np.float32
        meta = json.loads(str(z["meta_json"]))
    assert meta["joints_mapped"]["left_wrist"] == "LeftHand"
    code, _, err = _cli(["character", "pose", str(chars["glb"]), "--body", str(tmp_path / "none.npy"), "--out", str(out)], capsys)
    assert code == 2 and "none.npy" in err


def _demo_clip(tmp_path):
    from b2f.motion.motionx import LAYOUT

    b = demo_body(40)
    parts = []
    for name, w in LAYOUT:
        if name == "root_orient":
            parts.append(b.root_orient)
        elif name == "pose_body":
            parts.append(b.body_pose.reshape(40, -1))
        elif name == "trans":
            parts.append(b.trans)
        else:
            parts.append(np.zeros((40, w), np.float32))
    path = tmp_path / "clip.npy"
    np.save(path, np.concatenate(parts, 1).astype(np.float32))
    return path
