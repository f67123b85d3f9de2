"""Augmented real bodies (``b2f synth --bodies --augment mirror,speed``, :mod:`b2f.synth.augment`)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from b2f.evaluation.evaluate import derangement
from b2f.evaluation.noise_floor import noise_floor, oracle_face
from b2f.mocap.cache import load_any_clip
from b2f.motion.fk import forward_kinematics
from b2f.motion.motionx import load_clip
from b2f.motion.skeleton import Skeleton, default_skeleton
from b2f.synth.augment import (
    SPEEDS,
    augmented_clips,
    mirror_clip,
    mirror_permutation,
    parse_augment,
    speed_clip,
    speed_frames,
)
from b2f.training.dataset import load_clip_set
from toolkit.cli import main as b2f_main

DATA = Path(__file__).parent / "data" / "bandai"
WAVE = "dataset-1_byebye_angry_001"


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    return load_any_clip(DATA / f"{WAVE}.bvh", cache_dir=tmp_path_factory.mktemp("imports"))


def _matrices(aa: np.ndarray) -> np.ndarray:
    return Rotation.from_rotvec(aa.reshape(-1, 3)).as_matrix()


def _symmetric(sk: Skeleton) -> Skeleton:
    """The rest skeleton made exactly left/right symmetric (average with its mirror)."""
    perm = mirror_permutation(sk.names)
    mirrored = sk.rest_joints * np.array([-1.0, 1.0, 1.0])
    return Skeleton(sk.names, sk.parents, 0.5 * (sk.rest_joints + mirrored[perm]))


def _sagittal_mirror(c, sk: Skeleton):
    """The world reflection of the module doc for clip ``c``: ``p -> M (p - c0) + c0``."""
    left = _matrices(c.root_orient[:1].astype(np.float64))[0] @ np.array([1.0, 0.0, 0.0])
    n = np.array([left[0], 0.0, left[2]]) / np.hypot(left[0], left[2])
    m, c0 = np.eye(3) - 2 * np.outer(n, n), c.trans[0].astype(np.float64) + sk.rest_joints[0]
    return lambda p: (p - c0) @ m.T + c0


def test_mirror_of_a_mirror_is_the_original(clip):
    twice = mirror_clip(mirror_clip(clip))
    for f in ("root_orient", "pose_body", "pose_hand", "pose_jaw"):
        np.testing.assert_allclose(_matrices(getattr(twice, f)), _matrices(getattr(clip, f)), atol=1e-5)
    np.testing.assert_allclose(twice.trans, clip.trans, atol=1e-5)
    assert twice.n_frames == clip.n_frames


def test_mirrored_left_hand_is_the_right_hand_mirrored(clip):
    # exactly on a symmetric rest skeleton; within the default skeleton's asymmetry (~1-2 cm) on it
    for sk, tol in ((_symmetric(default_skeleton()), 1e-4), (default_skeleton(), 0.03)):
        m = mirror_clip(clip, sk)
        p0 = forward_kinematics(sk, clip.root_orient, clip.body_pose, clip.trans).positions.numpy()
        p1 = forward_kinematics(sk, m.root_orient, m.body_pose, m.trans).positions.numpy()
        reflect = _sagittal_mirror(clip, sk)
        for a, b in (("left_wrist", "right_wrist"), ("right_wrist", "left_wrist"), ("head", "head")):
            err = np.abs(p1[:, sk.index(a)] - reflect(p0[:, sk.index(b)])).max()
            assert err < tol, (a, b, err)
    # the wave moves to the other hand: the original waves with one wrist higher than the other
    sk = default_skeleton()
    p0 = forward_kinematics(sk, clip.root_orient, clip.body_pose, clip.trans).positions.numpy()
    p1 = forward_kinematics(sk, m.root_orient, m.body_pose, m.trans).positions.numpy()
    li, ri = sk.index("left_wrist"), sk.index("right_wrist")
    assert np.sign((p0[:, li, 1] - p0[:, ri, 1]).mean()) == -np.sign((p1[:, li, 1] - p1[:, ri, 1]).mean())


def test_speed_copy_has_the_expected_length_and_samples(clip):
    for s in SPEEDS + (0.5,):
        fast = speed_clip(clip, s)
        assert fast.n_frames == speed_frames(clip.n_frames, s) == int(np.floor((clip.n_frames - 1) / s)) + 1
        assert fast.name == f"{clip.name}_speed{s:g}"
    slow = speed_clip(clip, 0.5)  # every second frame lies on a source frame
    np.testing.assert_allclose(_matrices(slow.root_orient[::2]), _matrices(clip.root_orient), atol=1e-5)
    np.testing.assert_allclose(_matrices(slow.pose_body[::2]), _matrices(clip.pose_body), atol=1e-5)
    np.testing.assert_allclose(slow.trans[::2], clip.trans, atol=1e-6)
    mid = 0.5 * (clip.trans[:-1] + clip.trans[1:])  # odd frames halfway, linear in translation
    np.testing.assert_allclose(slow.trans[1::2], mid, atol=1e-6)
    with pytest.raises(ValueError):
        speed_clip(clip, 0)


def test_augment_names_and_copies(clip):
    assert parse_augment("mirror, speed") == ("mirror", "speed") and parse_augment("") == ()
    with pytest.raises(ValueError, match="unknown augmentation 'flip'"):
        parse_augment("mirror,flip")
    labels = [lab for lab, _ in augmented_clips(clip, ("mirror", "speed"))]
    assert labels == ["mirror"] + [f"speed{s:g}" for s in SPEEDS]
    assert [lab for lab, _ in augmented_clips(clip, ("speed",), min_frames=10**6)] == []


@pytest.fixture(scope="module")
def worlds(tmp_path_factory):
    src = tmp_path_factory.mktemp("bodies")
    for f in DATA.glob("*.bvh"):
        shutil.copy(f, src / f.name)
    out = tmp_path_factory.mktemp("aug")
    for name, extra in (("plain", []), ("aug", ["--augment", "mirror,speed"])):
        rc = b2f_main(["synth", "--bodies", str(src), "--out", str(out / name), "--holdout-content", "byebye",
                       "--seed", "5", "--no-progress", *extra])
        assert rc == 0
    return out


def test_cli_augments_training_clips_only(worlds):
    plain, aug = worlds / "plain", worlds / "aug"
    wa = json.loads((aug / "train" / "world.json").read_text())
    wp = json.loads((plain / "train" / "world.json").read_text())
    held = json.loads((aug / "heldout" / "world.json").read_text())
    assert held["clip_names"] == [WAVE] and held["augment"] == []  # held-out clips are never augmented
    assert wa["augment"] == ["mirror", "speed"] and len(set(wa["clip_index"])) == len(wa["clip_index"])
    expected = set(wp["clip_names"])
    for stem in wp["clip_names"]:
        n = load_clip(plain / "train" / "motion_data" / "smplx_322" / "captured" / f"{stem}.npy").n_frames
        expected |= {f"{stem}_mirror"} | {f"{stem}_speed{s:g}" for s in SPEEDS if speed_frames(n, s) >= 30}
    assert set(wa["clip_names"]) == expected and len(expected) > len(wp["clip_names"]) + 3
    for stem in wp["clip_names"] + [WAVE]:  # the captured clips are the same as without --augment
        part = "train" if stem in wp["clip_names"] else "heldout"
        for sub in ("motion_data/smplx_322", "arkit"):
            a, b = (np.load(w / part / sub / "captured" / f"{stem}.npy") for w in (aug, plain))
            np.testing.assert_array_equal(a, b)
    stem = wp["clip_names"][0]
    meta = json.loads((aug / "train" / "meta" / "captured" / f"{stem}_mirror.json").read_text())
    assert meta["augment"] == "mirror" and meta["split"] == "train" and meta["persona"]["from_label"]


def test_augmented_faces_come_from_the_augmented_bodies(worlds):
    train = worlds / "aug" / "train"
    clips = load_clip_set(train, "features")
    for name in clips.names:  # the oracle (rules on the stored body) is the truth less blinks and noise
        truth = clips.faces[clips.names.index(name)]
        o = oracle_face(train, name)
        assert o.shape == truth.shape
        err = np.sqrt(((o[:, :50] - truth[:, :50]) ** 2).sum(1))
        spread = np.sqrt(((truth[:, :50] - truth[:, :50].mean(0)) ** 2).sum(1)).mean()
        assert 0.0 < np.median(err) < 0.2, (name, np.median(err))  # the noise's level
        assert spread < 0.3 or np.median(err) < 0.5 * spread, (name, np.median(err), spread)
    floor = noise_floor(train, clips.names, clips.faces, derangement(len(clips), 0))
    assert floor.l2 < floor.l2_deranged and 0 < floor.face_std
    stem = next(n for n in clips.names if n.endswith("_mirror")).removesuffix("_mirror")
    a = np.load(train / "arkit" / "captured" / f"{stem}.npy")
    b = np.load(train / "arkit" / "captured" / f"{stem}_mirror.npy")
    assert a.shape == b.shape and not np.allclose(a, b)  # its own face, not a copy


def test_cli_rejects_an_unknown_augmentation(tmp_path, capsys):
    with pytest.raises(SystemExit):
        b2f_main(["synth", "--bodies", str(DATA), "--out", str(tmp_path / "w"), "--augment", "flip"])
    assert "unknown augmentation 'flip'" in capsys.readouterr().err
