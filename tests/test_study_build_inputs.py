"""Broken inputs fail before anything is generated or rendered, with a message naming the problem."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from study.stimuli.builder import build_study


def _clip(path: Path, frames: int = 75) -> Path:
    from b2f.motion.motionx import MotionXClip, save_clip

    rng = np.random.default_rng(len(path.name))
    arr = np.zeros((frames, 322), np.float32)
    arr[:, 3:66] = 0.1 * rng.standard_normal((frames, 63))
    save_clip(MotionXClip.from_array(arr, name=path.stem), path)
    return path


TOML = """
[study]
id = "broken"
title = "Broken inputs"
[model]
checkpoint = "{ckpt}"
[clips]
paths = ["c0.npy", "c1.npy", "c2.npy", "c3.npy", "c4.npy"]
main = 2
duration_s = 2.0
[style]
clip = "c4.npy"
[[experiments]]
preset = "{preset}"
[catch]
clips = 2
[presentation]
main_trials = 2
[render]
width = 64
height = 64
inset_size = 24
{render_extra}
"""


@pytest.fixture
def study_dir(tmp_path) -> Path:
    for i in range(5):
        _clip(tmp_path / f"c{i}.npy")
    return tmp_path


def _build(study_dir: Path, **fmt) -> Path:
    values = {"ckpt": "default", "preset": "misaligned", "render_extra": ""} | fmt
    toml = study_dir / "study.toml"
    toml.write_text(TOML.format(**values))
    out = study_dir / "pkg"
    called = []
    with pytest.raises((ValueError, FileNotFoundError)) as err:
        build_study(toml, out, workers=1, progress=False, on_validated=lambda: called.append(1))
    assert not called, "validation passed although an input is broken"
    assert not out.exists(), "something was written for a broken study"
    return err


def test_missing_clip(study_dir):
    (study_dir / "c1.npy").unlink()
    err = _build(study_dir)
    assert err.type is FileNotFoundError and "c1.npy" in str(err.value)


def test_unknown_experiment_preset(study_dir):
    err = _build(study_dir, preset="mismatched")
    assert "unknown experiment preset 'mismatched'" in str(err.value)
    assert "study.toml" in str(err.value)


def test_bad_checkpoint(study_dir):
    (study_dir / "bad.pt").write_bytes(b"this is not a checkpoint")
    err = _build(study_dir, ckpt="bad.pt")
    assert "[model] checkpoint" in str(err.value) and "bad.pt" in str(err.value)


def test_missing_checkpoint(study_dir):
    err = _build(study_dir, ckpt="nowhere.pt")
    assert "nowhere.pt" in str(err.value) and "not found" in str(err.value)


def test_clip_too_short(study_dir):
    _clip(study_dir / "c2.npy", frames=40)
    err = _build(study_dir)
    assert "c2.npy" in str(err.value) and "has 40 frames" in str(err.value)


def test_unknown_render_setting(study_dir):
    err = _build(study_dir, render_extra="shadows = true")
    assert "[render] shadows: unknown key" in str(err.value)


def test_bad_render_value(study_dir):
    err = _build(study_dir, render_extra="crf = 20\nfps = 0")
    assert "[render]" in str(err.value) and "fps" in str(err.value)
