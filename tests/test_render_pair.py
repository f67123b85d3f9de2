"""Side-by-side stimuli through real OSMesa and real ffmpeg: the halves differ exactly where the
conditions differ, the step condition holds the body for 30 frames, the MP4 is browser-safe."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from conftest import require

from render.avatar.expressions import expression_weights
from render.conditions import CONDITIONS, condition_side, fit_length, step_indices
from render.config import RenderConfig
from render.motion import demo_body

pytest.importorskip("pyrender")

# small sides keep the test fast; the layout logic is size-independent
CFG = dict(width=160, height=160, inset_size=64, inset_margin=6, label_size=20)


def _happy_track(t: int) -> np.ndarray:
    ramp = 0.6 + 0.4 * np.sin(np.arange(t) / 3.0)[:, None]
    return (expression_weights("happy")[None] * ramp).astype(np.float32)


def _render(left, right, cfg):
    from render.stimulus import PairRenderer, gl_context

    pair = PairRenderer(left, right, cfg)
    with gl_context(cfg) as gl:
        frames = np.stack([f.copy() for f in pair.frames(gl)])
    return pair, frames


def _halves(frames, cfg):
    return frames[:, :, : cfg.width], frames[:, :, cfg.width :]


@pytest.mark.requires_gl
def test_static_vs_aligned_differs_only_in_the_face(gl_ok):
    cfg = RenderConfig(**CFG)
    t = 8
    body = demo_body(t)
    pair, frames = _render(condition_side("aligned", body, _happy_track(t)), condition_side("static", body), cfg)
    assert frames.shape == (t, cfg.height, 2 * cfg.width, 3)
    left, right = _halves(frames, cfg)
    allowed = np.zeros((cfg.height, cfg.width), dtype=bool)
    ix0, iy0, ix1, iy1 = cfg.inset_box()
    allowed[iy0:iy1, ix0:ix1] = True
    lx0, ly0, lx1, ly1 = pair.compositor.label_box()
    allowed[ly0:ly1, lx0:lx1] = True  # "A" vs "B"
    half = cfg.divider // 2
    allowed[:, cfg.width - half :] = True  # the divider covers the left side's last columns
    allowed[:, :half] = True  # ... and the right side's first ones
    for i in range(t):
        diff = np.any(left[i] != right[i], axis=-1)
        x0, y0, x1, y1 = pair.face_box(0, i)
        assert pair.face_box(1, i) == (x0, y0, x1, y1)  # same body, same camera
        face = np.zeros_like(allowed)
        face[y0:y1, x0:x1] = True
        assert not np.any(diff & ~(allowed | face)), f"frame {i}: body pixels differ"
        assert np.any(diff & face & ~allowed), f"frame {i}: the main view's face does not differ"
        inset = diff[iy0 + cfg.inset_border : iy1 - cfg.inset_border, ix0 + cfg.inset_border : ix1 - cfg.inset_border]
        assert inset.mean() > 0.01, f"frame {i}: the face inset does not differ"


@pytest.mark.requires_gl
def test_step_holds_the_body_for_30_frames(gl_ok):
    cfg = RenderConfig(**CFG)
    t = 34
    body = demo_body(t)
    pair, frames = _render(condition_side("static", body), condition_side("step", body), cfg)
    left, right = _halves(frames, cfg)
    for i in range(1, 30):
        assert np.array_equal(right[i], right[0]), f"step side changed at frame {i}"
    assert not np.array_equal(right[30], right[29])  # the pose jumps once a second
    for i in range(31, t):
        assert np.array_equal(right[i], right[30])
    # the continuous body keeps moving within the first second
    assert sum(not np.array_equal(left[i], left[i - 1]) for i in range(1, 30)) >= 25


def test_conditions_build_the_right_sides():
    t = 45
    body = demo_body(t)
    face = _happy_track(t)
    other = _happy_track(20)[:, ::-1].copy()
    assert np.array_equal(condition_side("aligned", body, face).arkit, face)
    assert not condition_side("static", body).arkit.any()
    mis = condition_side("misaligned", body, face, other_arkit=other)
    assert np.array_equal(mis.arkit[:20], other) and np.array_equal(mis.arkit[20:40], other)  # looped
    step = condition_side("step", body)
    assert np.array_equal(step_indices(t), np.repeat([0, 30], [30, 15]))
    assert np.array_equal(step.body.body_pose[29], body.body_pose[0])
    assert np.array_equal(step.body.body_pose[30], body.body_pose[30])
    assert not step.arkit.any()
    assert fit_length(face, 10).shape == (10, 51)
    assert set(CONDITIONS) == {"aligned", "static", "misaligned", "step"}
    with pytest.raises(ValueError, match="unknown condition"):
        condition_side("mirrored", body)
    with pytest.raises(ValueError, match="another body"):
        condition_side("misaligned", body, face)


@pytest.mark.requires_gl
@pytest.mark.requires_ffmpeg
def test_render_pair_writes_a_browser_safe_mp4_and_poster(gl_ok, tmp_path, ffmpeg_exe):
    require(shutil.which("ffprobe") is not None, "no ffprobe binary")
    from render.stimulus import render_pair
    from render.video import probe

    cfg = RenderConfig(**CFG, ffmpeg=ffmpeg_exe)
    t = 12
    body = demo_body(t)
    out = tmp_path / "pair.mp4"
    info = render_pair(condition_side("aligned", body, _happy_track(t)), condition_side("static", body), out, cfg,
                       poster=tmp_path / "poster.png")  # fmt: skip
    facts = probe(out)
    assert facts["codec"] == "h264" and facts["pix_fmt"] == "yuv420p" and facts["faststart"]
    assert (facts["width"], facts["height"], facts["frames"], facts["fps"]) == (2 * cfg.width, cfg.height, t, 30.0)
    assert (info.frames, info.width, info.height, info.fps) == (t, 2 * cfg.width, cfg.height, 30)
    assert info.duration_s == pytest.approx(t / 30)
    import hashlib

    assert info.sha256 == hashlib.sha256(out.read_bytes()).hexdigest() and info.bytes == out.stat().st_size
    from PIL import Image

    with Image.open(tmp_path / "poster.png") as im:
        assert im.size == (2 * cfg.width, cfg.height)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pair.mp4", "poster.png"]


@pytest.mark.requires_gl
@pytest.mark.requires_ffmpeg
def test_cli_renders_from_files(gl_ok, tmp_path, ffmpeg_exe):
    require(shutil.which("ffprobe") is not None, "no ffprobe binary")
    from render.cli import main
    from render.video import probe

    t = 10
    body = demo_body(t)
    clip = np.zeros((t, 322), dtype=np.float32)
    # Motion-X layout: root_orient 0:3, pose_body 3:66, ..., trans 309:312
    clip[:, 0:3] = body.root_orient
    clip[:, 3:66] = body.body_pose.reshape(t, 63)
    clip[:, 309:312] = body.trans
    np.save(tmp_path / "clip.npy", clip)
    np.save(tmp_path / "face.npy", _happy_track(t))
    out = tmp_path / "out.mp4"
    code = main(["--body", str(tmp_path / "clip.npy"), "--face-a", str(tmp_path / "face.npy"), "--face-b", "static",
                 "--out", str(out), "--size", "128"])  # fmt: skip
    assert code == 0
    facts = probe(out)
    assert (facts["width"], facts["height"], facts["frames"]) == (256, 128, t)
    with pytest.raises(ValueError, match=r"\(T, 51\)"):
        np.save(tmp_path / "bad.npy", np.zeros((t, 50)))
        main(["--body", str(tmp_path / "clip.npy"), "--face-a", str(tmp_path / "bad.npy"), "--face-b", "static",
              "--out", str(out)])  # fmt: skip
