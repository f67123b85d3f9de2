"""The builder feeds the model the body input its checkpoint was trained on (``extra["body_kind"]``).

A ``smpl_pose_input`` checkpoint takes the raw SMPL-X root + body axis-angles ``(T, 66)``, not the
144-dim content feature; the faces of the package must be generated from that pose input, exactly
as ``b2f generate`` does for the same clip and style.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import require
from study_build_support import require_default_models

TOML = """
[study]
id = "pose-input"
title = "A smpl_pose_input model"

[model]
checkpoint = "{ckpt}"

[clips]
directory = "{clips}"
main = 2
duration_s = 1.0

[style]
clip = "{style}"

[[experiments]]
preset = "static"

[catch]
clips = 1

[presentation]
main_trials = 2
catch_trials = 1

[render]
width = 64
height = 64
inset_size = 24
inset_margin = 2
inset_border = 1
label_size = 10
"""


@pytest.fixture(scope="module")
def pose_study(tmp_path_factory) -> Path:
    import torch

    from b2f.model import B2F
    from b2f.model.checkpoint import save_checkpoint
    from b2f.model.config import make_config
    from b2f.synth.world import generate_world

    require_default_models()
    root = tmp_path_factory.mktemp("pose_study")
    generate_world(root / "world", 5, seed=4, duration_s=1.5, progress=False)
    torch.manual_seed(0)
    model = B2F(make_config("tiny", "fixed", "smpl_pose_input"))
    assert model.cfg.body_dim == 66
    ckpt = save_checkpoint(root / "pose.pt", kind="b2f", model=model.state_dict(),
                           model_config=model.cfg.to_dict(), extra={"body_kind": "smpl_pose"})
    clips = root / "world" / "motion_data" / "smplx_322" / "synthetic"
    (root / "study.toml").write_text(TOML.format(ckpt=ckpt, clips=clips, style=clips / "clip_00004.npy"))
    return root


def test_faces_come_from_the_pose_input(pose_study: Path) -> None:
    from b2f.motion.motionx import load_clip
    from study.stimuli.faces import Faces as _Faces
    from study.stimuli.inputs import validate_inputs

    inputs = validate_inputs(pose_study / "study.toml", pose_study / "pkg")
    assert inputs.generator.body_kind == "smpl_pose"
    clip_id = inputs.plan.main[0].id
    _, arkit, face = _Faces(inputs, pose_study / "pkg").arkit(clip_id, "study")
    clip = inputs.clips[clip_id]
    body = np.concatenate([clip.clip.root_orient, clip.clip.pose_body], axis=1)  # (T, 66)
    expected = inputs.generator.generate(body, inputs.styles["study"])
    np.testing.assert_allclose(face, expected, atol=1e-6)
    assert face.shape == (clip.n_frames, 53) and arkit.shape == (clip.n_frames, 51)
    # the same clip through the FaceGenerator method that b2f generate uses
    whole = load_clip(clip.path).slice(0, clip.n_frames)
    np.testing.assert_allclose(inputs.generator.body_input(whole), body, atol=0)


@pytest.mark.requires_gl
@pytest.mark.requires_ffmpeg
def test_a_pose_input_checkpoint_builds_a_package(pose_study: Path, gl_ok) -> None:
    require(shutil.which("ffmpeg") is not None, "ffmpeg is not installed")
    from study.manifest.check import check_package
    from study.stimuli.builder import build_study

    result = build_study(pose_study / "study.toml", pose_study / "pkg", workers=1, progress=False)
    assert result.faces_generated > 0 and result.rendered == len(result.manifest.stimuli) + 1
    assert check_package(pose_study / "pkg").ok
