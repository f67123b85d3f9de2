"""End to end: a small study from the synthetic world, built with real B2F, OSMesa and ffmpeg.

One package is built per module (3 main clips of 2 s, 1 step catch, 1 instructed catch, the
practice trial, small 128x128 sides) and checked against its videos; the incremental-build tests
work on a copy of it.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import require
from study_build_support import require_default_models

from study.manifest.check import check_package, probe_video
from study.manifest.media import decode_video
from study.manifest.reader import load_manifest
from study.stimuli.builder import build_study
from study.stimuli.derangement import random_derangement

FPS = 30
SIDE = 128  # [render] width = height
INSET, MARGIN, BORDER = 48, 4, 2


def study_toml(world: Path, static_style: str = 'clip = "{w}/clip_00005.npy"\nframes = [0, 60]') -> str:
    w = world / "motion_data" / "smplx_322" / "synthetic"
    return f"""
[study]
id = "e2e"
title = "End-to-end study"
seed = 11

[model]
checkpoint = "default"
converter = "default"

[clips]
paths = ["{w}/clip_00001.npy", "{w}/clip_00002.npy", "{world}/legs.npy",
         "{w}/clip_00003.npy", "{w}/clip_00004.npy", "{w}/clip_00000.npy"]
main = 3
duration_s = 2.0

[style]
clip = "{w}/clip_00005.npy"

[[experiments]]
preset = "static"
clips = ["legs", "clip_00001"]
[experiments.style]
{static_style.format(w=w)}

[[experiments]]
preset = "misaligned"
derangement_seed = 5

[catch]
clips = 1

[instructed]
clips = 1
answer = "slightly_b"

[presentation]
main_trials = 2
catch_trials = 1
seed = 99

[render]
width = {SIDE}
height = {SIDE}
inset_size = {INSET}
inset_margin = {MARGIN}
inset_border = {BORDER}
label_size = 16
"""


def _legs_only_clip(src: Path, dst: Path) -> None:
    """A clip whose root, spine, neck and head never move while hips and knees swing: the head
    (and so the face close-up) stands still while the body moves."""
    from b2f.motion.motionx import load_clip, save_clip

    clip = load_clip(src)
    t = np.arange(clip.n_frames) / FPS
    clip.root_orient[:] = clip.root_orient[0]
    clip.trans[:] = clip.trans[0]
    pose = np.zeros_like(clip.pose_body).reshape(-1, 21, 3)
    swing = 0.5 * np.sin(2 * np.pi * 1.5 * t)
    pose[:, 0, 0], pose[:, 1, 0] = swing, -swing  # hips (joints 1, 2) about x
    pose[:, 3, 0], pose[:, 4, 0] = 0.6 * np.abs(swing), 0.6 * np.abs(swing)  # knees (4, 5)
    clip.pose_body[:] = pose.reshape(-1, 63)
    save_clip(clip, dst)


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> Path:
    require(shutil.which("ffmpeg") is not None, "ffmpeg is not installed")
    from b2f.synth.world import generate_world

    root = tmp_path_factory.mktemp("world")
    generate_world(root, 6, seed=3, duration_s=2.5, progress=False)
    _legs_only_clip(root / "motion_data" / "smplx_322" / "synthetic" / "clip_00000.npy", root / "legs.npy")
    require_default_models()
    return root


@pytest.fixture(scope="module")
def built(world, tmp_path_factory):
    d = tmp_path_factory.mktemp("study")
    toml = d / "study.toml"
    toml.write_text(study_toml(world))
    result = build_study(toml, d / "pkg", workers=2, progress=False)
    return toml, result


def frames_of(path: Path) -> np.ndarray:
    """``(T, H, W, 3)`` uint8 decoded frames (ffmpeg)."""
    return decode_video(path)


def test_manifest_matches_the_videos(built):
    toml, result = built
    m = load_manifest(result.out_dir)
    # 2 static + 3 misaligned clips + 1 catch + 1 instructed, each in both side orders, + practice
    assert len(m.stimuli) == 2 * (2 + 3 + 1 + 1)
    assert result.rendered == len(m.stimuli) + 1 and result.reused == 0
    report = check_package(result.out_dir)
    assert report.ok, report.problems
    import hashlib

    for s in [*m.stimuli, m.practice]:
        path = result.out_dir / s.file
        assert path.name == f"{s.sha256}.mp4"  # the file name is its content hash
        assert hashlib.sha256(path.read_bytes()).hexdigest() == s.sha256
        p = probe_video(path)
        assert (p.frames, p.width, p.height, p.codec, p.pix_fmt) == (2 * FPS, 2 * SIDE, SIDE, "h264", "yuv420p")
        assert s.duration_s == pytest.approx(2.0) and path.stat().st_size == s.bytes
        assert (result.out_dir / s.poster).is_file()
    for sides in m.pairs("static").values():
        assert set(sides) == {"A", "B"}
        assert (sides["A"].side_a, sides["A"].side_b) == ("aligned", "static")
        assert (sides["B"].side_a, sides["B"].side_b) == ("static", "aligned")
        assert sides["A"].sha256 != sides["B"].sha256
    assert m.study_file == toml.read_text()
    assert m.seeds["presentation"] == 99 and m.seeds["derangement"] == 5
    assert {"toolkit", "torch", "numpy", "ffmpeg"} <= set(m.versions)
    assert (result.out_dir / "contact_sheet.png").is_file()
    assert not (result.out_dir / ".cache" / "tmp").exists()


def test_derangement_is_saved_and_has_no_fixed_point(built):
    _, result = built
    exp = load_manifest(result.out_dir).experiment("misaligned")
    assert all(k != v for k, v in exp.derangement.items())
    assert sorted(exp.derangement.values()) == sorted(exp.clips)
    # the recorded seed reproduces the pairing
    assert exp.derangement == random_derangement(exp.clips, 5)


def _side(frame: np.ndarray, k: int) -> np.ndarray:
    return frame[:, k * SIDE + 2 : (k + 1) * SIDE - 2] if k == 0 else frame[:, SIDE + 2 : 2 * SIDE]


def _inset(frames: np.ndarray, k: int) -> np.ndarray:
    x1 = SIDE - MARGIN
    x0, y0, y1 = x1 - INSET, MARGIN, MARGIN + INSET
    ox = k * SIDE
    return frames[:, y0 + BORDER : y1 - BORDER, ox + x0 + BORDER : ox + x1 - BORDER].astype(np.float32)


def test_static_face_never_changes_while_the_body_moves(built):
    _, result = built
    m = load_manifest(result.out_dir)
    stim = m.pairs("static")["static:legs"]["A"]  # aligned on the left, static on the right
    frames = frames_of(result.out_dir / stim.file)
    static_face = _inset(frames, 1)
    # the static side's face close-up is the same image in every frame (H.264 noise only) ...
    face_change = np.abs(static_face - static_face[:1]).mean(axis=(1, 2, 3))
    assert face_change.max() < 1.5, face_change
    # ... while its body moves: the lower half of the main view changes a lot
    body = frames[:, SIDE // 2 :, SIDE + 2 : 2 * SIDE - INSET - MARGIN].astype(np.float32)
    body_change = np.abs(body - body[:1]).mean(axis=(1, 2, 3))
    assert body_change.max() > 5 * max(face_change.max(), 0.5), (body_change.max(), face_change.max())
    # and the aligned side's face is not the neutral face
    aligned_face = _inset(frames, 0)
    assert np.abs(aligned_face - static_face).mean() > 1.0


def test_step_holds_each_pose_for_30_frames(built):
    _, result = built
    stim = load_manifest(result.out_dir).pairs("anything", "catch")["catch:clip_00003"]["B"]
    assert (stim.side_a, stim.side_b, stim.baseline) == ("step", "aligned", "step")
    frames = frames_of(result.out_dir / stim.file).astype(np.float32)
    step_side = frames[:, :, : SIDE - 2]  # side A
    d = np.abs(np.diff(step_side, axis=0)).mean(axis=(1, 2, 3))  # d[t-1]: frame t vs t-1
    within = np.delete(d, [29])  # every change except frame 30 (hold 30 frames, then jump)
    assert within.max() < 0.5, within  # H.264 noise only: the pose is held
    # the encoder spills some of the jump into the frames next to it (the face close-up jumps
    # with the head since it tracks it): away from the jump the held frames are codec noise only
    away = np.delete(d, [28, 29, 30])
    assert d[29] > 4 * away.max() and d[29] > 2 * within.max(), (d[29], away.max(), within.max())
    # the jump shows the pose of frame 30: about as far from frame 0 as the animated side moved
    anim = frames[:, :, SIDE + 2 :]
    assert d[29] > 0.5 * np.abs(anim[30] - anim[0]).mean(), (d[29], np.abs(anim[30] - anim[0]).mean())
    # while the animated side moves within the holds: over each 30-frame hold it travels far
    # more than the held side (codec noise only; per-frame changes of a slow clip are about
    # the size of that noise, so whole holds are compared)
    holds = [(s, s + 29) for s in range(0, len(frames) - 29, 30)]
    anim_travel = np.mean([np.abs(anim[b] - anim[a]).mean() for a, b in holds])
    held_travel = np.mean([np.abs(step_side[b] - step_side[a]).mean() for a, b in holds])
    print("travel over a hold: animated", anim_travel, "held", held_travel)
    assert anim_travel > 4 * max(held_travel, 0.05), (anim_travel, held_travel)


def test_instructed_catch_carries_the_instruction_and_expected_answer(built):
    _, result = built
    m = load_manifest(result.out_dir)
    instructed = [s for s in m.stimuli if s.kind == "instructed"]
    assert len(instructed) == 2 and {s.method_side for s in instructed} == {"A", "B"}
    for s in instructed:
        assert s.expected == {q.id: "slightly_b" for q in m.study.questions}
        assert "Slightly B" in s.instruction
    # the banner is burned in: the bottom rows are the dark banner, unlike a main stimulus
    banner = frames_of(result.out_dir / instructed[0].file)[:, -8:].astype(np.float32)
    plain = frames_of(result.out_dir / m.stimuli[0].file)[:, -8:].astype(np.float32)
    assert banner.mean() < 60 < plain.mean()


def test_rerun_renders_nothing_and_a_style_change_rebuilds_only_what_depends_on_it(built, world, tmp_path):
    toml, first = built
    pkg = tmp_path / "pkg"
    shutil.copytree(first.out_dir, pkg)
    again = build_study(toml, pkg, workers=2, progress=False)
    assert again.rendered == 0 and again.faces_generated == 0
    assert again.reused == first.rendered
    before = load_manifest(pkg)

    toml2 = tmp_path / "study.toml"
    toml2.write_text(study_toml(world, static_style='clip = "{w}/clip_00004.npy"'))
    changed = build_study(toml2, pkg, workers=2, progress=False)
    after = load_manifest(pkg)
    # only the static experiment's 2 faces and its 4 videos depend on that experiment's style
    assert changed.rendered == 4 and changed.faces_generated == 2, (changed.rendered, changed.faces_generated)
    old = {(s.pair, s.method_side): s.sha256 for s in before.stimuli}
    new = {(s.pair, s.method_side): s.sha256 for s in after.stimuli}
    for key, sha in new.items():
        assert (sha != old[key]) == key[0].startswith("static:"), key
    assert after.practice.sha256 == before.practice.sha256
    assert check_package(pkg).ok
    # stale videos of the old style were removed from the package
    assert len(list((pkg / "videos").glob("*.mp4"))) == len({s.sha256 for s in after.stimuli}) + 1


def test_check_finds_a_modified_video_and_a_missing_side_order(built, tmp_path):
    from study.manifest.cli import check_main

    _, result = built
    pkg = tmp_path / "pkg"
    shutil.copytree(result.out_dir, pkg, ignore=shutil.ignore_patterns(".cache", "faces"))
    m = load_manifest(pkg)
    victim = pkg / m.stimuli[0].file
    data = bytearray(victim.read_bytes())
    data[len(data) // 2] ^= 0xFF
    victim.write_bytes(bytes(data))
    report = check_package(pkg)
    assert not report.ok and any("sha256" in p for p in report.problems)
    assert check_main([str(pkg)]) == 1

    raw = json.loads((pkg / "manifest.json").read_text())
    raw["stimuli"] = [s for s in raw["stimuli"] if not (s["pair"] == "static:legs" and s["method_side"] == "B")]
    (pkg / "manifest.json").write_text(json.dumps(raw))
    report = check_package(pkg)
    assert any("static:legs" in p for p in report.problems)
