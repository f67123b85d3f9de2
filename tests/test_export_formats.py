"""``b2f export-faces``: Live Link Face CSV, JSON, NPZ, Motion-X merge and BVH.

The converter used here is the authors' (``flame_to_arkit_official_io.pt``), so the expected ARKit
values are its outputs; the CSV layout below is Live Link Face's, as written in the header lists of
public Live Link Face tools (e.g. PyLiveLinkFace-based importers: ``Timecode,BlendShapeCount,
EyeBlinkLeft,...,TongueOut,HeadYaw,...,RightEyeRoll``).
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import torch
from scipy.spatial.transform import Rotation

from b2f.arkit.names import ARKIT_NAMES, ARKIT_NAMES_52
from b2f.export.cli import main
from b2f.export.faces import export_face, load_face_npz
from b2f.motion.motionx import MotionXClip, load_clip, save_clip
from b2f.motion.skeleton import BODY_JOINT_NAMES

T = 95  # crosses three second boundaries at 30 fps

# Live Link Face CSV header, verbatim from the app's export (see module docstring)
LLF_COLUMNS = (
    "Timecode,BlendShapeCount,EyeBlinkLeft,EyeLookDownLeft,EyeLookInLeft,EyeLookOutLeft,EyeLookUpLeft,"
    "EyeSquintLeft,EyeWideLeft,EyeBlinkRight,EyeLookDownRight,EyeLookInRight,EyeLookOutRight,"
    "EyeLookUpRight,EyeSquintRight,EyeWideRight,JawForward,JawRight,JawLeft,JawOpen,MouthClose,"
    "MouthFunnel,MouthPucker,MouthRight,MouthLeft,MouthSmileLeft,MouthSmileRight,MouthFrownLeft,"
    "MouthFrownRight,MouthDimpleLeft,MouthDimpleRight,MouthStretchLeft,MouthStretchRight,"
    "MouthRollLower,MouthRollUpper,MouthShrugLower,MouthShrugUpper,MouthPressLeft,MouthPressRight,"
    "MouthLowerDownLeft,MouthLowerDownRight,MouthUpperUpLeft,MouthUpperUpRight,BrowDownLeft,"
    "BrowDownRight,BrowInnerUp,BrowOuterUpLeft,BrowOuterUpRight,CheekPuff,CheekSquintLeft,"
    "CheekSquintRight,NoseSneerLeft,NoseSneerRight,TongueOut,HeadYaw,HeadPitch,HeadRoll,LeftEyeYaw,"
    "LeftEyePitch,LeftEyeRoll,RightEyeYaw,RightEyePitch,RightEyeRoll"
).split(",")


@pytest.fixture
def converter_path(reference_dir):
    return reference_dir / "flame_to_arkit_official_io.pt"


@pytest.fixture
def face_file(tmp_path):
    rng = np.random.default_rng(0)
    expr = np.clip(rng.normal(size=(T, 50)), -3, 3).astype(np.float32)
    jaw = np.stack([rng.uniform(0, 0.3, T), rng.normal(0, 0.02, T), rng.normal(0, 0.02, T)], 1).astype(np.float32)
    path = tmp_path / "take01.npz"
    np.savez(path, expression=expr, jaw=jaw, fps=np.int64(30), meta_json=np.array(json.dumps({"seed": 3})))
    return path


@pytest.fixture
def body_file(tmp_path):
    rng = np.random.default_rng(1)
    z = lambda w, s: (rng.normal(size=(T, w)) * s).astype(np.float32)  # noqa: E731
    clip = MotionXClip(
        root_orient=z(3, 0.3), pose_body=z(63, 0.3), pose_hand=z(90, 0.1), pose_jaw=z(3, 0.1),
        face_expr=z(50, 1.0), face_shape=z(100, 0.5), trans=z(3, 0.5), betas=z(10, 0.5),
    )  # fmt: skip
    return save_clip(clip, tmp_path / "body01.npy")


def test_csv_layout_values_and_timecodes(tmp_path, face_file, converter_path):
    out = export_face(face_file, tmp_path / "out", ("csv", "npz"), converter=converter_path)
    df = pd.read_csv(out["csv"])
    assert list(df.columns) == LLF_COLUMNS
    assert len(df) == T
    assert (df["BlendShapeCount"] == 61).all()
    # 30 fps non-drop timecode: frame i -> HH:MM:SS:FF with FF = i % 30; sub-frame .000
    expected_tc = [f"00:00:{i // 30:02d}:{i % 30:02d}.000" for i in range(T)]
    assert df["Timecode"].tolist() == expected_tc
    assert df["Timecode"][30] == "00:00:01:00.000" and df["Timecode"][94] == "00:00:03:04.000"
    shapes = df[LLF_COLUMNS[2:54]].to_numpy()
    assert shapes.min() >= 0.0 and shapes.max() <= 1.0
    assert (df["TongueOut"] == 0).all() and (df[LLF_COLUMNS[54:]] == 0).all().all()
    # values = clamp(converter raw output), column by column (CSV written with 6 decimals)
    with np.load(out["npz"]) as z:
        raw = z["arkit_raw"]
    assert raw.min() < 0  # the official converter goes slightly negative: clamping is exercised
    for name in ARKIT_NAMES:
        col = df[name[0].upper() + name[1:]].to_numpy()
        np.testing.assert_allclose(col, np.clip(raw[:, ARKIT_NAMES.index(name)], 0, 1), atol=1e-6)


def test_npz_raw_matches_official_converter(tmp_path, face_file, converter_path):
    from b2f.arkit.converter import load_official_converter

    out = export_face(face_file, tmp_path / "out", ("npz",), converter=converter_path)
    face = load_face_npz(face_file)
    x = torch.zeros(T, 103)
    x[:, :50] = torch.as_tensor(face.expression)
    x[:, 100:] = torch.as_tensor(face.jaw)
    with torch.no_grad():
        expected = load_official_converter(converter_path)(x).numpy()
    with np.load(out["npz"]) as z:
        np.testing.assert_allclose(z["arkit_raw"], expected, atol=1e-5)
        assert z["arkit"].shape == (T, 52)
        assert tuple(z["names"]) == ARKIT_NAMES_52
        assert int(z["fps"]) == 30
        assert json.loads(str(z["meta_json"]))["face_meta"] == {"seed": 3}


def test_json_matches_npz(tmp_path, face_file, converter_path):
    out = export_face(face_file, tmp_path / "out", ("json", "npz"), converter=converter_path)
    payload = json.loads(out["json"].read_text())
    assert payload["names"] == list(ARKIT_NAMES_52)
    assert payload["fps"] == 30 and payload["n_frames"] == T
    with np.load(out["npz"]) as z:
        np.testing.assert_allclose(np.array(payload["frames"]), z["arkit"], atol=1e-6)


def test_motionx_merge_round_trip(tmp_path, face_file, body_file):
    out = export_face(face_file, tmp_path / "out", ("motionx",), body=body_file)
    merged, body, face = load_clip(out["motionx"]), load_clip(body_file), load_face_npz(face_file)
    np.testing.assert_array_equal(merged.face_expr, face.expression)
    np.testing.assert_array_equal(merged.pose_jaw, face.jaw)
    for name in ("root_orient", "pose_body", "pose_hand", "face_shape", "trans", "betas"):
        np.testing.assert_array_equal(getattr(merged, name), getattr(body, name))


def _parse_bvh(text: str):
    """Minimal BVH reader: joints (name, parent, offset, n_channels) and the motion matrix."""
    tokens = text.split()
    joints, stack, i = [], [], 0
    while tokens[i] != "MOTION":
        tok = tokens[i]
        if tok in ("ROOT", "JOINT"):
            joints.append([tokens[i + 1], stack[-1] if stack else -1, None, 0])
            i += 2
        elif tok == "End":
            joints.append(["end", stack[-1], None, 0])
            i += 2
        elif tok == "{":
            stack.append(len(joints) - 1)
            i += 1
        elif tok == "}":
            stack.pop()
            i += 1
        elif tok == "OFFSET":
            joints[stack[-1]][2] = np.array([float(v) for v in tokens[i + 1 : i + 4]])
            i += 4
        elif tok == "CHANNELS":
            joints[stack[-1]][3] = int(tokens[i + 1])
            i += 2 + int(tokens[i + 1])
        else:
            i += 1
    n_frames = int(tokens[tokens.index("Frames:") + 1])
    frame_time = float(tokens[tokens.index("Time:") + 1])
    start = tokens.index("Time:") + 2
    motion = np.array([float(v) for v in tokens[start:]]).reshape(n_frames, -1)
    return joints, motion, frame_time


def test_bvh_reproduces_forward_kinematics(tmp_path, face_file, body_file):
    from b2f.motion.fk import clip_joints

    out = export_face(face_file, tmp_path / "out", ("bvh",), body=body_file)
    joints, motion, frame_time = _parse_bvh(out["bvh"].read_text())
    assert frame_time == pytest.approx(1 / 30, abs=1e-6)
    assert motion.shape[0] == T
    real = [k for k, j in enumerate(joints) if j[0] != "end"]
    assert len(real) == 22 and motion.shape[1] == 6 + 3 * 21
    # forward kinematics of the BVH as any reader does it: R_local = Rz Rx Ry (degrees)
    pos = np.zeros((T, len(joints), 3))
    rot = np.zeros((T, len(joints), 3, 3))
    col = 0
    for k, (_, parent, offset, nch) in enumerate(joints):
        if nch == 0:
            continue
        if nch == 6:
            p = motion[:, col : col + 3] + offset
            col += 3
        else:
            p = pos[:, parent] + np.einsum("tij,j->ti", rot[:, parent], offset)
        local = Rotation.from_euler("ZXY", motion[:, col : col + 3], degrees=True).as_matrix()
        col += 3
        rot[:, k] = local if nch == 6 else np.einsum("tij,tjk->tik", rot[:, parent], local)
        pos[:, k] = p
    fk = clip_joints(load_clip(body_file))  # the toolkit's FK (b2f.motion.fk) on the same clip
    names = [joints[k][0] for k in real]  # hierarchy (depth-first) order
    assert sorted(names) == sorted(BODY_JOINT_NAMES)
    expected = fk.positions.numpy()[:, [BODY_JOINT_NAMES.index(n) for n in names]] * 100.0  # m -> cm
    np.testing.assert_allclose(pos[:, real], expected, atol=1e-3)


def test_refuses_to_overwrite_and_bad_requests(tmp_path, face_file, converter_path):
    out_dir = tmp_path / "out"
    export_face(face_file, out_dir, ("csv",), converter=converter_path)
    with pytest.raises(FileExistsError, match="take01_arkit.csv"):
        export_face(face_file, out_dir, ("csv",), converter=converter_path)
    export_face(face_file, out_dir, ("csv",), converter=converter_path, overwrite=True)
    with pytest.raises(ValueError, match="--body"):
        export_face(face_file, out_dir, ("motionx",))
    with pytest.raises(ValueError, match="unknown export format"):
        export_face(face_file, out_dir, ("fbx",))
    bad = tmp_path / "bad.npz"
    np.savez(bad, expression=np.zeros((4, 50)))
    with pytest.raises(ValueError, match="jaw"):
        export_face(bad, out_dir, ("csv",), converter=converter_path)


def test_body_length_mismatch_is_an_error(tmp_path, face_file, body_file):
    short = tmp_path / "short.npy"
    save_clip(load_clip(body_file).slice(0, 50), short)
    with pytest.raises(ValueError, match="50 frames"):
        export_face(face_file, tmp_path / "out", ("motionx",), body=short)


def test_cli_writes_all_formats(tmp_path, face_file, body_file, converter_path, capsys):
    code = main([
        str(face_file), "--out-dir", str(tmp_path / "cli"), "--formats", "csv,json,npz,motionx,bvh",
        "--body", str(body_file), "--converter", str(converter_path), "--rig", "cc4_extended",
    ])  # fmt: skip
    assert code == 0
    names = sorted(p.name for p in (tmp_path / "cli").iterdir())
    assert names == sorted([
        "take01_arkit.csv", "take01_arkit.json", "take01_arkit.npz", "take01_motionx.npy",
        "take01_body.bvh", "take01_cc4_extended.csv",
    ])  # fmt: skip
    assert "csv:" in capsys.readouterr().out
    rig = pd.read_csv(tmp_path / "cli" / "take01_cc4_extended.csv")
    assert len(rig) == T and "Brow_Raise_Inner_L" in rig.columns
