"""Real motion in (issue 15): ``.bvh`` and AMASS ``.npz`` accepted everywhere a clip is.

A study package builds from a folder of BVH files (the manifest records each clip's source file
and hash, imports are cached in ``DIR/.cache/imports``), ``b2f generate --body X.bvh`` and
``b2f render --body X.bvh`` work, and ``b2f.training.dataset.load_clip_set`` (``b2f evaluate --data``,
``b2f train --data``) reads BVH folders. The BVH files come from ``b2f.mocap.synthetic_bvh``: a
walking-and-waving actor, small (2 main clips of 1 s, 128-px sides) so the build stays quick.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import require
from study_build_support import require_default_models

from b2f.mocap.cache import IMPORTER_VERSION
from b2f.mocap.synthetic_bvh import make_bvh

FPS = 30
SIDE = 128
#: the BVH folder: (file, convention, rest pose, units, up, fps, seed); one in a sub-folder
BVH_FILES = (
    ("walk_cmu.bvh", "cmu", "apose", "cm", "y", 120.0, 0),
    ("wave_mixamo.bvh", "mixamo", "tpose", "cm", "y", 30.0, 1),
    ("session2/take_bandai.bvh", "bandai", "tpose", "m", "z", 30.0, 2),
)


def _write_bvh_folder(folder: Path) -> None:
    for name, conv, rest, units, up, fps, seed in BVH_FILES:
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(make_bvh(conv, rest=rest, units=units, up=up, fps=fps, seconds=1.6, seed=seed).text)
    (folder / ".hidden.bvh").write_text("not a BVH; hidden files are skipped")


def _style_clip(path: Path, frames: int = 60) -> Path:
    """A Motion-X clip whose face moves (BVH carries no face to take a style from)."""
    from b2f.motion.motionx import MotionXClip, save_clip

    t = np.arange(frames) / FPS
    clip = MotionXClip.from_array(np.zeros((frames, 322), np.float32), name=path.stem)
    clip.face_expr[:, :4] = 1.5 * np.sin(2 * np.pi * np.outer(t, [0.5, 0.8, 1.1, 0.3]))
    clip.pose_jaw[:, 0] = 0.15 * (1 + np.sin(2 * np.pi * t))
    return save_clip(clip, path)


STUDY_TOML = f"""
[study]
id = "bvh-study"
title = "Own mocap"
seed = 3

[model]
checkpoint = "default"
converter = "default"

[clips]
directory = "mocap"
main = 2
duration_s = 1.0

[style]
clip = "style.npy"

[[experiments]]
preset = "static"

[catch]
clips = 1

[presentation]
main_trials = 2
catch_trials = 1
seed = 9

[render]
width = {SIDE}
height = {SIDE}
inset_size = 44
inset_margin = 3
inset_border = 1
label_size = 12
"""


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    require(shutil.which("ffmpeg") is not None, "ffmpeg is not installed")
    require_default_models()
    from study.stimuli.builder import build_study

    d = tmp_path_factory.mktemp("bvh_study")
    _write_bvh_folder(d / "mocap")
    _style_clip(d / "style.npy")
    (d / "study.toml").write_text(STUDY_TOML)
    result = build_study(d / "study.toml", d / "pkg", workers=2, progress=False)
    return d, result


def test_study_builds_from_a_bvh_folder(built):
    from study.manifest.check import check_package
    from study.manifest.reader import load_manifest

    d, result = built
    m = load_manifest(result.out_dir)
    assert check_package(result.out_dir).ok
    # sorted by path: session2/take_bandai, walk_cmu are main; wave_mixamo is the catch clip
    assert m.experiments[0].clips == ["take_bandai", "walk_cmu"]
    assert {s.clip for s in m.stimuli} == {"take_bandai", "walk_cmu", "wave_mixamo"}
    assert len(m.stimuli) == 2 * (2 + 1)
    # the manifest records each clip's source file (relative to the study folder) and its hash
    files = {Path(name).stem: name for name, *_ in BVH_FILES}
    assert set(m.clips) == set(files)
    for cid, rec in m.clips.items():
        assert rec.source == f"mocap/{files[cid]}" and rec.format == "bvh"
        assert rec.sha256 == hashlib.sha256((d / rec.source).read_bytes()).hexdigest()
        assert rec.import_options == {"skeleton": "auto", "units": "auto", "up": "auto", "importer_version": IMPORTER_VERSION}
    raw = json.loads(result.manifest_path.read_text())
    assert raw["clips"]["walk_cmu"]["source"] == "mocap/walk_cmu.bvh"
    # imports are cached in the package, by content hash (+ options, importer version)
    cached = sorted((result.out_dir / ".cache" / "imports").glob("*.npy"))
    assert sorted(p.name.split("-")[0] for p in cached) == sorted(r.sha256 for r in m.clips.values())
    sidecar = json.loads(cached[0].with_suffix(".json").read_text())
    assert sidecar["kind"] == "bvh" and sidecar["options"]["skeleton"] == "auto"


def test_the_avatar_moves_as_the_source(built):
    """The rendered body walks: the avatar's side changes over the video (not a still pose)."""
    from study.manifest.media import decode_video
    from study.manifest.reader import load_manifest

    _, result = built
    m = load_manifest(result.out_dir)
    stim = next(s for s in m.stimuli if s.clip == "walk_cmu" and s.method_side == "A")
    frames = decode_video(result.out_dir / stim.file).astype(np.float32)  # (T, H, 2W, 3)
    assert frames.shape[0] == FPS  # 1 s cut
    side_b = frames[:, :, SIDE:]  # the static-face side: only the body moves
    changed = np.abs(side_b[-1] - side_b[0]).max(axis=-1) > 40  # (H, W)
    assert changed.mean() > 0.01, "the avatar's body does not move between the first and last frame"


def test_rebuild_reuses_imports_and_videos(built):
    from study.stimuli.builder import build_study

    d, result = built
    cache = result.out_dir / ".cache" / "imports"
    before = {p.name: p.stat().st_mtime_ns for p in cache.iterdir()}
    again = build_study(d / "study.toml", d / "pkg", workers=1, progress=False)
    assert again.rendered == 0 and again.faces_generated == 0
    assert {p.name: p.stat().st_mtime_ns for p in cache.iterdir()} == before  # nothing re-imported


def test_bvh_style_reference_is_refused(built, tmp_path):
    from study.stimuli.inputs import validate_inputs

    d, _ = built
    toml = d / "study_bvh_style.toml"
    toml.write_text(STUDY_TOML.replace('clip = "style.npy"', 'clip = "mocap/walk_cmu.bvh"'))
    with pytest.raises(ValueError, match=r"\[style\]: .*walk_cmu.bvh: a BVH / body-only motion file carries no face"):
        validate_inputs(toml, tmp_path / "pkg")


def test_clips_import_table(tmp_path):
    """``[clips.import]``: the importer's options, checked; a mapping TOML resolved."""
    from study.stimuli.study_file import load_study_config

    (tmp_path / "mocap").mkdir()
    (tmp_path / "rig.toml").write_text("[joints]\n")
    toml = tmp_path / "s.toml"
    toml.write_text(STUDY_TOML.replace("duration_s = 1.0", 'duration_s = 1.0\nimport = { skeleton = "rig.toml", units = "cm" }'))
    imp = load_study_config(toml).clips.import_options
    assert (imp.skeleton, imp.units, imp.up) == (str(tmp_path / "rig.toml"), "cm", "auto")
    toml.write_text(STUDY_TOML.replace("duration_s = 1.0", 'duration_s = 1.0\nimport = { up = "x" }'))
    with pytest.raises(ValueError, match=r"\[clips.import\] up: expected one of auto, y, z"):
        load_study_config(toml)


def test_cache_key_includes_the_import_options(tmp_path):
    from b2f.mocap.cache import ImportOptions, load_any_clip

    src = tmp_path / "walk.bvh"
    src.write_text(make_bvh("cmu", units="cm", seconds=0.5).text)
    cache = tmp_path / "cache"
    auto = load_any_clip(src, cache)
    cm = load_any_clip(src, cache, ImportOptions(units="cm"))
    np.testing.assert_allclose(cm.to_array(), auto.to_array(), atol=1e-6)  # same result, own entry
    assert len(list(cache.glob("*.npy"))) == 2
    load_any_clip(src, cache, ImportOptions(units="cm"))  # a hit
    assert len(list(cache.glob("*.npy"))) == 2
    with pytest.raises(ValueError, match="at least 100 needed"):
        load_any_clip(src, cache, min_frames=100)


def test_load_clip_set_reads_bvh_and_amass(tmp_path):
    """``b2f evaluate --data`` / ``b2f train --data``: a folder of BVH (and Motion-X) clips."""
    from b2f.training.dataset import load_clip_set

    data = tmp_path / "data"
    _write_bvh_folder(data)
    _style_clip(data / "face_clip.npy")
    clips = load_clip_set(data, import_cache=tmp_path / "cache")
    assert clips.names == ["face_clip", "take_bandai", "walk_cmu", "wave_mixamo"]
    assert all(b.shape == (f.shape[0], 144) for b, f in zip(clips.bodies, clips.faces, strict=True))
    assert not np.any(clips.faces[1]) and np.any(clips.faces[0])  # an imported clip's face is zero
    assert len(list((tmp_path / "cache").glob("*.npy"))) == 3


@pytest.mark.requires_gl
@pytest.mark.requires_ffmpeg
def test_generate_and_render_take_a_bvh(gl_ok, ffmpeg_exe, tmp_path, monkeypatch):
    """``b2f generate --body X.bvh`` then ``b2f render --body X.bvh`` (the dispatcher's main)."""
    require_default_models()
    from toolkit.cli import main

    monkeypatch.setenv("B2F_CACHE_DIR", str(tmp_path / "cache"))
    body = tmp_path / "walk.bvh"
    body.write_text(make_bvh("cmu", rest="apose", fps=120.0, seconds=1.0).text)
    style = _style_clip(tmp_path / "style.npy")
    assert main(["generate", "--body", str(body), "--style", str(style), "--out", str(tmp_path / "face.npz")]) == 0
    with np.load(tmp_path / "face.npz") as z:
        assert z["expression"].shape == (31, 50)  # 1 s at 30 fps (+ the last frame)
        assert json.loads(str(z["meta_json"]))["body_source"] == str(body)
    assert len(list((tmp_path / "cache" / "imports").glob("*.npy"))) == 1
    out = tmp_path / "pair.mp4"
    assert main(["render", "--body", str(body), "--face-a", str(tmp_path / "face.npz"), "--face-b", "static",
                 "--out", str(out), "--size", "64", "--max-frames", "12"]) == 0
    from render.video import probe

    facts = probe(out)
    assert (facts["width"], facts["height"], facts["frames"]) == (128, 64, 12)

def test_generate_refuses_a_bvh_style(tmp_path, capsys):
    require_default_models()
    from toolkit.cli import main

    body = tmp_path / "walk.bvh"
    body.write_text(make_bvh("cmu", seconds=0.5).text)
    code = main(["generate", "--body", str(body), "--style", str(body), "--out", str(tmp_path / "f.npz")])
    assert code == 2 and "carries no face" in capsys.readouterr().err
    assert not (tmp_path / "f.npz").exists()
