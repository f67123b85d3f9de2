"""Motion-X reader: layout, .npy/.npz, validation errors, directory loading, CLI errors."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from b2f.motion.motionx import (
    FRAME_DIM,
    LAYOUT,
    SLICES,
    MotionXClip,
    load_clip,
    load_directory,
    save_clip,
)
from toolkit.cli import main as b2f_main


def _array(t: int = 12, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(t, FRAME_DIM)).astype(np.float32)


def test_layout_matches_motionx_322():
    # widths from the issue / OFFICIAL_B2F.md §6.4: 3, 63, 90, 3, 50, 100, 3, 10
    assert [w for _, w in LAYOUT] == [3, 63, 90, 3, 50, 100, 3, 10]
    assert FRAME_DIM == 322
    assert SLICES["face_expr"] == slice(159, 209) and SLICES["trans"] == slice(309, 312)


def test_npy_round_trip_and_fields(tmp_path):
    arr = _array()
    np.save(tmp_path / "a.npy", arr)
    clip = load_clip(tmp_path / "a.npy")
    assert clip.name == "a" and clip.n_frames == 12 and clip.fps == 30.0
    np.testing.assert_array_equal(clip.pose_jaw, arr[:, 156:159])
    assert clip.body_pose.shape == (12, 21, 3)
    np.testing.assert_array_equal(clip.to_array(), arr)
    part = clip.slice(2, 5)
    assert part.n_frames == 3
    np.testing.assert_array_equal(part.trans, arr[2:5, 309:312])


def test_npz_named_keys_with_constant_betas(tmp_path):
    arr = _array()
    clip = MotionXClip.from_array(arr)
    d = {n: getattr(clip, n) for n, _ in LAYOUT}
    d["betas"] = d["betas"][0]  # (10,) as many tools store it
    np.savez(tmp_path / "b.npz", **d)
    got = load_clip(tmp_path / "b.npz")
    np.testing.assert_array_equal(got.betas, np.broadcast_to(arr[0, 312:], (12, 10)))
    np.testing.assert_array_equal(got.root_orient, arr[:, :3])


def test_save_clip_is_atomic_and_readable(tmp_path):
    clip = MotionXClip.from_array(_array())
    for suffix in (".npy", ".npz"):
        p = save_clip(clip, tmp_path / "sub" / f"c{suffix}")
        np.testing.assert_array_equal(load_clip(p).to_array(), clip.to_array())
    assert sorted(x.name for x in (tmp_path / "sub").iterdir()) == [
        "c.npy",
        "c.npz",
    ]  # no temp files left


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda p: np.save(p, np.zeros(322, np.float32)), "rank 2"),
        (lambda p: np.save(p, np.zeros((5, 321), np.float32)), "width 322"),
        (
            lambda p: np.save(p, np.where(np.arange(322) == 7, np.nan, 0.0)[None].repeat(3, 0)),
            "NaN/inf",
        ),
        (lambda p: np.save(p, np.full((3, 322), np.inf)), "NaN/inf"),
        (lambda p: p.write_bytes(b"not a numpy file at all"), "unreadable"),
        (lambda p: np.save(p, np.zeros((2, 322), np.float32)), "at least 4"),
    ],
)
def test_bad_files_give_one_line_errors_naming_the_file(tmp_path, make, needle):
    p = tmp_path / "bad.npy"
    make(p)
    with pytest.raises(ValueError) as exc:
        load_clip(p, min_frames=4)
    msg = str(exc.value)
    assert str(p) in msg and needle in msg and "\n" not in msg


def test_npz_missing_key_and_missing_file(tmp_path):
    np.savez(tmp_path / "c.npz", root_orient=np.zeros((3, 3)))
    with pytest.raises(ValueError, match="lacks key"):
        load_clip(tmp_path / "c.npz")
    with pytest.raises(FileNotFoundError, match="nope.npy"):
        load_clip(tmp_path / "nope.npy")


def test_directory_with_one_bad_clip_loads_the_rest(tmp_path, caplog):
    # Motion-X tree: <subset>/<folder>/<clip>.npy
    for i in range(3):
        save_clip(MotionXClip.from_array(_array(seed=i)), tmp_path / "humman" / "f1" / f"c{i}.npy")
    bad = tmp_path / "aist" / "f2" / "broken.npy"
    bad.parent.mkdir(parents=True)
    bad.write_bytes(b"\x93NUMPY garbage")
    with caplog.at_level(logging.WARNING, logger="b2f.motion.motionx"):
        res = load_directory(tmp_path)
    assert sorted(c.name for c in res.clips) == ["c0", "c1", "c2"]
    assert len(res.errors) == 1 and res.errors[0][0] == bad and "broken.npy" in res.errors[0][1]
    assert any("broken.npy" in r.getMessage() for r in caplog.records)


def test_cli_bad_file_one_line_error_and_exit_2(tmp_path, capsys):
    bad_map = tmp_path / "mat_final.npy"
    np.save(bad_map, np.zeros((52, 100), np.float32))
    code = b2f_main(
        ["synth", "--out", str(tmp_path / "w"), "--clips", "1", "--arkit-map", str(bad_map)]
    )
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert (
        err.count("\n") == 0
        and "b2f synth: error:" in err
        and "mat_final.npy" in err
        and "(51, 103)" in err
    )
