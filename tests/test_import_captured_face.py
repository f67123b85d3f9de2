"""Issue 35, point 1: paired body + face captures (BEAT2 ``smplxflame_30``, SMPL-X files with
expressions) are imported with their faces; all expression coefficients ride in the clip's
``.capture.npz`` side-car; a face of the wrong width is refused, an all-zero face warned about."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO_ROOT, require

from b2f.mocap.cache import find_motion_files, load_any_clip, load_face_clip
from b2f.mocap.importer import import_motion, import_motion_info, write_motion_clip
from b2f.motion.captured_face import capture_path
from b2f.motion.motionx import find_clip_files, load_clip, save_clip
from toolkit.cli import main as b2f

SHARED_BEAT2 = REPO_ROOT.parent / "shared" / "mocap" / "beat2" / "2_scott_0_1_1.npz"
SHIPPED_BEAT2 = REPO_ROOT / "b2f" / "data" / "captured" / "2_scott_0_1_1.npz"


def _beat2(path: Path, n: int = 40, fps: int = 30, seed: int = 0, **override) -> Path:
    """A small file in BEAT2's smplxflame_30 layout (random, finite)."""
    rng = np.random.default_rng(seed)
    poses = 0.1 * rng.standard_normal((n, 165))
    poses[:, :3] = 0.0  # upright, y up
    data = dict(poses=poses.astype(np.float32), expressions=rng.standard_normal((n, 100)),
                trans=np.zeros((n, 3)), betas=np.zeros(300, np.float32), model=np.str_("smplx2020"),
                gender=np.str_("neutral"), mocap_frame_rate=np.int32(fps))
    data.update(override)
    np.savez(path, **data)
    return path


def test_the_shared_beat2_recording_comes_in_with_its_face(tmp_path):
    require(SHARED_BEAT2.is_file(), f"{SHARED_BEAT2} is absent")
    z = np.load(SHARED_BEAT2)
    assert b2f(["import-motion", str(SHARED_BEAT2), "--out", str(tmp_path / "a.npy")]) == 0
    clip = load_clip(tmp_path / "a.npy")
    np.testing.assert_allclose(clip.pose_jaw, z["poses"][:, 66:69], atol=1e-5)
    np.testing.assert_allclose(clip.face_expr, z["expressions"][:, :50], atol=1e-5)
    assert capture_path(tmp_path / "a.npy").is_file()
    np.testing.assert_allclose(clip.capture.expressions, z["expressions"], atol=1e-5)  # all 100 kept
    np.testing.assert_allclose(clip.capture.eyes, z["poses"][:, 69:75], atol=1e-5)
    assert clip.capture.has_eyes
    # the body is what the body-only import gave (hands and betas included)
    np.testing.assert_allclose(clip.pose_body, z["poses"][:, 3:66], atol=1e-5)
    np.testing.assert_allclose(clip.pose_hand, z["poses"][:, 75:165], atol=1e-5)
    np.testing.assert_allclose(clip.betas[0], z["betas"][:10], atol=1e-6)


def test_the_shipped_copy_is_the_shared_recording():
    shipped = np.load(SHIPPED_BEAT2)
    assert SHIPPED_BEAT2.stat().st_size <= 3 * 2**20
    assert shipped["poses"].shape == (1906, 165) and shipped["expressions"].shape == (1906, 100)
    require(SHARED_BEAT2.is_file(), f"{SHARED_BEAT2} is absent")
    z = np.load(SHARED_BEAT2)
    for key in ("poses", "expressions", "trans", "betas"):
        np.testing.assert_allclose(shipped[key], z[key], atol=1e-6)


def test_the_side_car_round_trips_is_skipped_by_scans_and_never_goes_stale(tmp_path):
    src = _beat2(tmp_path / "1_wayne_0_1_1.npz")
    clip = import_motion(src)
    for suffix in (".npy", ".npz"):
        out = write_motion_clip(clip, tmp_path / "clips" / f"c{suffix}")
        back = load_clip(out)
        np.testing.assert_array_equal(back.capture.expressions, clip.capture.expressions)
        np.testing.assert_array_equal(back.face_expr, clip.capture.expressions[:, :50])
        assert back.slice(5, 9).capture.n_frames == 4
    assert [p.name for p in find_clip_files(tmp_path / "clips")] == ["c.npy", "c.npz"]
    assert [p.name for p in find_motion_files(tmp_path / "clips")] == ["c.npy", "c.npz"]
    clip.capture = None
    save_clip(clip, tmp_path / "clips" / "c.npy")  # now a clip without a captured face
    assert not capture_path(tmp_path / "clips" / "c.npy").exists()
    assert load_clip(tmp_path / "clips" / "c.npy").capture is None


def test_the_import_cache_keeps_the_face(tmp_path):
    src = _beat2(tmp_path / "2_scott_0_1_1.npz")
    first = load_any_clip(src, tmp_path / "cache")
    again = load_any_clip(src, tmp_path / "cache")  # from the cache entry and its side-car
    assert list((tmp_path / "cache").glob("*.capture.npz"))
    np.testing.assert_array_equal(again.capture.expressions, first.capture.expressions)
    np.testing.assert_array_equal(again.pose_jaw, first.pose_jaw)


def test_a_smplx_parameter_file_with_expression_and_jaw_pose_keys(tmp_path):
    rng = np.random.default_rng(1)
    n = 30
    path = tmp_path / "show_fit.npz"
    np.savez(path, global_orient=np.zeros((n, 3)), body_pose=0.1 * rng.standard_normal((n, 63)),
             transl=np.zeros((n, 3)), jaw_pose=0.05 * rng.standard_normal((n, 3)),
             expression=rng.standard_normal((n, 50)), fps=np.float32(30))
    clip, info = import_motion_info(path)
    z = np.load(path)
    np.testing.assert_allclose(clip.pose_jaw, z["jaw_pose"], atol=1e-6)
    np.testing.assert_allclose(clip.face_expr, z["expression"], atol=1e-6)
    assert info.face == "50 expressions, jaw, eyes"
    np.savez(path, global_orient=np.zeros((n, 3)), body_pose=np.zeros((n, 63)), transl=np.zeros((n, 3)),
             left_hand_pose=np.zeros((n, 12)), fps=30)
    with pytest.raises(ValueError, match=r"show_fit.npz: 'left_hand_pose' must be \(30, 45\).*PCA"):
        import_motion(path)


def test_a_face_is_resampled_with_the_body(tmp_path):
    n = 61
    t = np.arange(n) / 60.0
    expr = np.repeat(np.sin(2 * np.pi * t)[:, None], 100, axis=1)  # a 1 Hz wave at 60 fps
    clip = import_motion(_beat2(tmp_path / "fast.npz", n=n, fps=60, expressions=expr))
    assert clip.n_frames == 31
    want = np.sin(2 * np.pi * np.arange(31) / 30.0)
    np.testing.assert_allclose(clip.face_expr[:, 0], want, atol=2e-3)
    assert clip.capture.n_frames == 31


def test_a_face_of_the_wrong_width_is_one_line_naming_the_file(tmp_path):
    bad = _beat2(tmp_path / "narrow.npz", expressions=np.zeros((40, 10)))
    with pytest.raises(ValueError, match=r"narrow.npz: 'expressions' must be \(40, E >= 50\)") as err:
        import_motion(bad)
    assert "\n" not in str(err.value)
    bad = _beat2(tmp_path / "short.npz", jaw_pose=np.zeros((39, 3)))
    with pytest.raises(ValueError, match=r"short.npz: 'jaw_pose' must be \(40, 3\)"):
        import_motion(bad)
    assert b2f(["import-motion", str(bad), "--out", str(tmp_path / "x.npy")]) == 2
    assert not (tmp_path / "x.npy").exists()


def test_a_body_with_an_all_zero_face_is_warned_about_and_imported_without_one(tmp_path, caplog):
    poses = np.zeros((20, 165), np.float32)
    path = _beat2(tmp_path / "still.npz", n=20, poses=poses, expressions=np.zeros((20, 100)))
    with caplog.at_level(logging.WARNING, logger="b2f.mocap.amass"):
        clip = import_motion(path)
    assert "has a body but an all-zero face" in caplog.text and "still.npz" in caplog.text
    assert clip.capture is None and not np.any(clip.face_expr)


def test_a_capture_is_a_style_reference_and_a_body_only_file_is_not(tmp_path):
    clip = load_face_clip(_beat2(tmp_path / "3_solomon_0_1_1.npz"), tmp_path / "cache")
    assert clip.capture is not None
    np.savez(tmp_path / "amass.npz", poses=np.zeros((10, 156)), trans=np.zeros((10, 3)), mocap_framerate=30)
    with pytest.raises(ValueError, match="amass.npz: a BVH / body-only motion file carries no face"):
        load_face_clip(tmp_path / "amass.npz", tmp_path / "cache")
