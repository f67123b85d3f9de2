"""Characters on screen: the head-tracking face close-up (mannequin and characters), rendering
a pair with a character, ``b2f render --character`` (real OSMesa, real ffmpeg)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from b2f.motion.skeleton import SMPLX_JOINT_NAMES
from render.closeup import head_track_poses
from render.config import RenderConfig
from render.motion import BodyMotion, SideSpec
from tests.character_support import RPM


def test_closeup_camera_sits_in_front_of_the_face_from_the_head_orientation():
    yaw = np.radians(70.0)
    r = np.array([[np.cos(yaw), 0, np.sin(yaw)], [0, 1, 0], [-np.sin(yaw), 0, np.cos(yaw)]])
    pitch = np.radians(-60.0)  # looking down (a bow)
    p = np.array([[1, 0, 0], [0, np.cos(pitch), -np.sin(pitch)], [0, np.sin(pitch), np.cos(pitch)]])
    rots = np.stack([np.eye(3), r, r @ p])
    centers = np.array([[0, 1.6, 0], [0.2, 1.6, 0.1], [0, 1.2, 0.3]])
    poses = head_track_poses(centers, rots, 0.85, smooth_frames=0.0)
    for k in range(3):
        fwd = rots[k][:, 2]
        assert np.allclose(poses[k, :3, 3], centers[k] + 0.85 * fwd)  # in front of the face
        assert np.allclose(poses[k, :3, 2], fwd)  # looking back at it (camera -z)
        assert np.allclose(poses[k, :3, 1], rots[k][:, 1])  # with the head's up
    # jitter is smoothed; a jump (a cut, the step condition) is not smoothed across, and a held
    # pose keeps exactly the same camera
    jitter = np.radians(2.0) * np.sin(np.arange(12) * 2.5)
    held = np.radians(np.r_[np.zeros(6), np.full(6, 40.0)])
    for yaws, smoothed in ((jitter, True), (held, False)):
        rs = np.stack([[[np.cos(y), 0, np.sin(y)], [0, 1, 0], [-np.sin(y), 0, np.cos(y)]] for y in yaws])
        c = np.tile([0.0, 1.6, 0.0], (12, 1))
        raw, smooth = head_track_poses(c, rs, 0.85, 0.0), head_track_poses(c, rs, 0.85, 2.0)
        assert np.allclose(np.linalg.det(smooth[:, :3, :3]), 1.0)
        assert (not np.allclose(smooth, raw)) == smoothed
    assert np.array_equal(smooth, raw)


def _turning_head(n: int) -> BodyMotion:
    """Arms down; the head turns 60 deg and tilts down 45 deg (neck + head)."""
    pose = np.zeros((n, 21, 3), np.float32)
    j = {name: SMPLX_JOINT_NAMES.index(name) - 1 for name in SMPLX_JOINT_NAMES[1:22]}
    pose[:, j["left_shoulder"], 2], pose[:, j["right_shoulder"], 2] = -1.2, 1.2
    pose[1:, j["neck"], 1] = np.radians(35.0)
    pose[1:, j["head"], 1] = np.radians(25.0)
    pose[2:, j["neck"], 0] = np.radians(30.0)
    pose[2:, j["head"], 0] = np.radians(15.0)
    return BodyMotion(np.zeros((n, 3)), pose, np.tile([0.0, 0.93, 0.0], (n, 1)))


@pytest.fixture(scope="module")
def glb(tmp_path_factory):
    from render.character.synthetic import HumanoidSpec, write_humanoid

    return write_humanoid(tmp_path_factory.mktemp("c") / "c.glb", HumanoidSpec(detail=0.6))


def _insets(config: RenderConfig) -> np.ndarray:
    from render.stimulus import render_pair_frames

    body = _turning_head(3)
    spec = SideSpec(body, np.zeros((3, 51), np.float32))
    frames = render_pair_frames(spec, spec, config)
    x0, y0, x1, y1 = config.inset_box()
    b = config.inset_border
    return frames[:, y0 + b : y1 - b, x0 + b : x1 - b].astype(np.float32)


@pytest.mark.requires_gl
@pytest.mark.parametrize("who", ["mannequin", "character"])
def test_face_closeup_follows_the_head_not_the_body(who, glb, gl_ok):
    # head turned and tilted: the head-tracked inset still shows the same frontal face, the
    # body-heading inset shows the side / top of the head
    kw = {"character": glb} if who == "character" else {}
    tracked = _insets(RenderConfig(inset_smooth_frames=0.0, **kw))
    by_body = _insets(RenderConfig(inset_follow="body", **kw))
    # the fixed world lights shade a turned face differently: compare the face's features by the
    # normalised correlation of grey levels in the middle of the inset
    c_tracked = [_ncc(tracked[k], tracked[0]) for k in (1, 2)]
    c_body = [_ncc(by_body[k], by_body[0]) for k in (1, 2)]
    assert min(c_tracked) > 0.8, c_tracked
    assert max(c_body) < min(c_tracked) - 0.15, (c_body, c_tracked)


def _ncc(a: np.ndarray, b: np.ndarray) -> float:
    h, w = a.shape[:2]
    a, b = (x[h // 5 : 4 * h // 5, w // 5 : 4 * w // 5].mean(-1).ravel() for x in (a, b))
    a, b = (a - a.mean()) / (a.std() + 1e-6), (b - b.mean()) / (b.std() + 1e-6)
    return float((a * b).mean())


@pytest.mark.requires_gl
@pytest.mark.skipif(not RPM.is_file(), reason=f"the real export is not here ({RPM}: shared/characters absent)")
def test_real_export_renders_its_body_with_a_neutral_face(gl_ok):
    from render.avatar.expressions import expression_weights
    from render.stimulus import render_pair_frames

    cfg = RenderConfig(character=RPM)
    body = _turning_head(2)
    happy = SideSpec(body, np.tile(expression_weights("happy"), (2, 1)))
    neutral = SideSpec(body, np.zeros((2, 51), np.float32))
    f = render_pair_frames(happy, neutral, cfg)
    left, right = f[:, :, : cfg.width], f[:, :, cfg.width :]
    # body pixels drawn (not the backdrop alone), and no ARKit morphs: both sides' faces identical
    # apart from the eyes (eyeLook* turns the eye joints)
    assert (np.abs(left.astype(int) - left[:1, :1].astype(int)).sum(-1) > 60).mean() > 0.03
    x0, y0, x1, y1 = cfg.inset_box()
    diff = np.abs(left[:, y0:y1, x0:x1].astype(int) - right[:, y0:y1, x0:x1].astype(int)).sum(-1)
    assert (diff > 30).mean() < 0.02


@pytest.mark.requires_gl
@pytest.mark.requires_ffmpeg
def test_render_cli_with_a_character(glb, tmp_path, capsys, gl_ok, ffmpeg_exe):
    from toolkit.cli import main

    clip = tmp_path / "clip.npy"
    from tests.test_character_loader import _demo_clip

    clip = _demo_clip(tmp_path)
    face = tmp_path / "a.npy"
    np.save(face, np.full((40, 51), 0.4, np.float32))
    out = tmp_path / "pair.mp4"
    code = main(["render", "--body", str(clip), "--face-a", str(face), "--face-b", "static", "--out", str(out),
                 "--character", str(glb), "--size", "128", "--max-frames", "6"])
    assert code == 0
    info = json.loads(capsys.readouterr().out)
    assert info["frames"] == 6 and info["width"] == 256 and out.stat().st_size == info["bytes"]
    bad = tmp_path / "bad.glb"
    bad.write_text("nope")
    code = main(["render", "--body", str(clip), "--face-a", "static", "--face-b", "static", "--out", str(out),
                 "--character", str(bad)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "bad.glb" in err[0]
