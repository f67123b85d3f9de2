"""``b2f export-faces --formats bvh`` -> ``b2f import-motion`` round trip, and malformed inputs."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from b2f.mocap.cli import main as import_main
from b2f.mocap.synthetic_bvh import make_bvh
from b2f.motion.motionx import MotionXClip, load_clip, save_clip

ROUND_TRIP_TOL = 1e-4  # rad, the bound


def _body_clip(n: int = 90, seed: int = 3) -> MotionXClip:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 30.0
    arr = np.zeros((n, 322), np.float32)
    freq, phase = rng.uniform(0.2, 1.5, 66), rng.uniform(0, 6, 66)
    arr[:, :66] = 0.6 * np.sin(2 * np.pi * freq * t[:, None] + phase)  # root + body rotations
    arr[:, 309:312] = np.stack([0.3 * np.sin(t), 1.3 + 0.02 * np.sin(4 * t), 1.0 * t], 1)
    return MotionXClip.from_array(arr, name="body")


def _angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (Rotation.from_rotvec(a.reshape(-1, 3)).inv() * Rotation.from_rotvec(b.reshape(-1, 3))).magnitude()


def test_export_bvh_then_import_returns_the_clip(tmp_path):
    from b2f.export.cli import main as export_main

    body = _body_clip()
    body_path = save_clip(body, tmp_path / "body.npy")
    face = tmp_path / "face.npz"
    np.savez(face, expression=np.zeros((body.n_frames, 50), np.float32), jaw=np.zeros((body.n_frames, 3), np.float32),
             fps=np.int64(30), meta_json=np.array("{}"))
    assert export_main([str(face), "--out-dir", str(tmp_path / "exp"), "--formats", "bvh", "--body", str(body_path)]) == 0
    bvh = tmp_path / "exp" / "face_body.bvh"
    out = tmp_path / "back.npy"
    assert import_main([str(bvh), "--out", str(out)]) == 0
    back = load_clip(out)
    assert back.n_frames == body.n_frames
    rot_err = max(_angles(back.root_orient, body.root_orient).max(), _angles(back.pose_body, body.pose_body).max())
    print(f"round trip: max rotation error {rot_err:.2e} rad, max translation error "
          f"{np.abs(back.trans - body.trans).max():.2e} m")
    assert rot_err < ROUND_TRIP_TOL
    np.testing.assert_allclose(back.pose_body, body.pose_body, atol=ROUND_TRIP_TOL)  # same axis-angles
    np.testing.assert_allclose(back.trans, body.trans, atol=1e-5)


# ---------------------------------------------------------------------------------------------
# malformed inputs: one line naming the problem, no output file

GOOD = make_bvh("cmu", seconds=0.2).text


def _break(kind: str) -> str:
    lines = GOOD.splitlines()
    motion = lines.index("MOTION")
    if kind == "not_bvh":
        return "name,frame,value\nHips,0,1.0\n"
    if kind == "truncated":
        return "\n".join(lines[: motion + 4]) + "\n"  # 'Frames: 7' but two rows
    if kind == "wrong_count":
        lines[motion + 4] = " ".join(lines[motion + 4].split()[:-2])
        return "\n".join(lines) + "\n"
    if kind == "nan":
        row = lines[motion + 5].split()
        row[7] = "nan"
        lines[motion + 5] = " ".join(row)
        return "\n".join(lines) + "\n"
    if kind == "not_a_number":
        row = lines[motion + 3].split()
        row[4] = "1.2.3"
        lines[motion + 3] = " ".join(row)
        return "\n".join(lines) + "\n"
    if kind == "unmapped":
        return GOOD.replace("LeftForeArm", "LeftLowerArmThing")
    if kind == "no_motion":
        return "\n".join(lines[:motion]) + "\n"
    if kind == "bad_hierarchy":
        return GOOD.replace("OFFSET", "OFSET", 3)
    raise AssertionError(kind)


MALFORMED = {
    "not_bvh": "not a BVH file",
    "truncated": "truncated MOTION block",
    "wrong_count": r"line \d+: frame 1 has \d+ values",
    "nan": r"line \d+: frame 2 channel 7 is NaN",
    "not_a_number": r"line \d+: value '1.2.3' is not a number",
    "unmapped": "required SMPL-X joint 'left_elbow' is unmapped",
    "no_motion": "no MOTION block",
    "bad_hierarchy": r"line \d+: expected 'OFFSET'",
}


@pytest.mark.parametrize("kind", list(MALFORMED))
def test_malformed_bvh_one_line_no_output(tmp_path, kind, capsys):
    from toolkit.cli import main as b2f_main

    src = tmp_path / f"{kind}.bvh"
    src.write_text(_break(kind))
    out = tmp_path / "out.npy"
    with pytest.raises(ValueError, match=MALFORMED[kind]) as exc:
        import_main([str(src), "--out", str(out)])
    message = str(exc.value)
    assert "\n" not in message and str(src) in message
    assert not out.exists() and list(tmp_path.iterdir()) == [src]
    # through the b2f dispatcher: one line on stderr, exit code 2
    assert b2f_main(["import-motion", str(src), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("b2f import-motion: error:") and str(src) in err[0]
    assert not out.exists()


def test_malformed_amass_and_missing_files(tmp_path):
    bad = tmp_path / "bad.npz"
    poses = np.zeros((10, 156))
    poses[4, 7] = np.nan
    np.savez(bad, poses=poses, trans=np.zeros((10, 3)), mocap_framerate=np.array(120.0))
    with pytest.raises(ValueError, match=r"bad.npz: 'poses' contains NaN/inf \(first at frame 4\)"):
        import_main([str(bad), "--out", str(tmp_path / "o.npy")])
    wide = tmp_path / "wide.npz"
    np.savez(wide, poses=np.zeros((10, 100)), trans=np.zeros((10, 3)), mocap_framerate=np.array(120.0))
    with pytest.raises(ValueError, match=r"wide.npz: 'poses' must be \(T, 156\)"):
        import_main([str(wide), "--out", str(tmp_path / "o.npy")])
    with pytest.raises(FileNotFoundError, match="nope.bvh"):
        import_main([str(tmp_path / "nope.bvh"), "--out", str(tmp_path / "o.npy")])
    assert not (tmp_path / "o.npy").exists()


def test_mapping_toml_errors(tmp_path):
    src = tmp_path / "a.bvh"
    src.write_text(GOOD)
    bad = tmp_path / "bad.toml"
    bad.write_text('[joints]\nleft_elbw = "LeftForeArm"\n')
    with pytest.raises(ValueError, match="'left_elbw' is not an SMPL-X body joint"):
        import_main([str(src), "--out", str(tmp_path / "o.npy"), "--skeleton", str(bad)])
    partial = tmp_path / "partial.toml"
    partial.write_text('base = "cmu"\n[joints]\nleft_wrist = "NoSuchHand"\n')
    with pytest.raises(ValueError, match=r"a.bvh: skeleton .*partial.toml.*'left_wrist' is unmapped \(looked for NoSuchHand\)"):
        import_main([str(src), "--out", str(tmp_path / "o.npy"), "--skeleton", str(partial)])
