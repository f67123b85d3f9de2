"""The shipped default on real captured bodies it never saw (issue 24).

A real-body world (``b2f synth --bodies``) made from the demo's captured clips — Bandai Namco
contents and styles held out of the default's training (docs/checkpoint.md) — and, when
``../shared/mocap`` is beside the checkout, the documented held-out split of the whole dataset.
The default's faces must move on them (the previous, procedural-only default moved 0.015 x as much
as on a procedural world), its input must lie in its training range and its face must follow the
body. Margins sit below the values measured for the shipped model (docs/model.md, "Real captured
bodies": face std 0.46 x / 0.41 x the procedural world's, 0.8 % / 1.6 % of values beyond 4 sigma,
aligned / deranged 0.65 / 0.77, amplitude 0.58 / 0.56) and are checked to fail for a generator
whose face stands still. The issue's own targets (0.5 x, amplitude 0.8-1.25, aligned / deranged
<= 0.55, below a ridge anchor) are not all reached: docs/model.md says which and why.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from b2f.evaluation.evaluate import clip_labels, evaluate_checkpoint
from b2f.inference.face_generator import FaceGenerator
from b2f.synth import generate_world
from b2f.synth.bodies import BANDAI_HOLDOUT_CONTENTS, BANDAI_HOLDOUT_STYLES, generate_body_world
from b2f.training.dataset import load_clip_set
from toolkit.demo.steps import DEMO_CLIPS

SHARED = Path(__file__).resolve().parents[2] / "shared" / "mocap" / "bandai-dataset-1" / "data"
MIN_STD_RATIO = 0.35  # face std on real clips / on a fresh procedural world (measured 0.41-0.46)
MAX_OOD_SHARE = 0.02  # issue 24: <= 2 % of feature values beyond 4 sigma (measured 0.8-1.6 %)
MIN_AMPLITUDE = 0.45  # against the truth's motion (measured 0.56-0.58; the oracle moves 0.64)
MAX_ALIGNED_OVER_DERANGED = 0.85  # measured 0.65-0.77


@pytest.fixture(scope="module")
def default():
    return FaceGenerator.from_checkpoint(None)


@pytest.fixture(scope="module")
def synthetic_std(default, tmp_path_factory):
    world = tmp_path_factory.mktemp("syn") / "w"
    generate_world(world, 16, seed=77, progress=False)
    clips = load_clip_set(world)
    return evaluate_checkpoint(default, clips, clip_labels(world, clips), seed=0).face_std


@pytest.fixture(scope="module")
def demo_real(tmp_path_factory):
    out = tmp_path_factory.mktemp("real") / "w"
    generate_body_world(DEMO_CLIPS, out, seed=3, progress=False)
    return load_clip_set(out / "train"), out / "train"


def test_demo_clips_are_held_out_of_the_default(default):
    trained = set(default.payload["extra"]["train_clips"])
    shipped = {p.stem for p in DEMO_CLIPS.glob("*.bvh")}
    assert shipped and not shipped & trained
    for stem in shipped:
        _, content, style, _ = stem.split("_")
        assert content in BANDAI_HOLDOUT_CONTENTS or style in BANDAI_HOLDOUT_STYLES, stem


def test_faces_move_on_real_bodies_and_the_input_is_in_range(default, synthetic_std, demo_real):
    clips, world = demo_real
    row = evaluate_checkpoint(default, clips, clip_labels(world, clips), seed=0)
    print("demo clips:", row, "synthetic face std", synthetic_std)
    assert row.face_std >= MIN_STD_RATIO * synthetic_std, (row.face_std, synthetic_std)
    assert row.ood_share <= MAX_OOD_SHARE, row
    assert row.l2_aligned <= MAX_ALIGNED_OVER_DERANGED * row.l2_deranged and row.l2_aligned < row.l2_static, row
    assert row.amplitude >= MIN_AMPLITUDE, row

    class Still(FaceGenerator):  # the failure this guards against: a face that stands still
        def generate(self, body, style):
            out = super().generate(body, style)
            return np.repeat(out.mean(0, keepdims=True), len(out), axis=0)

    still = evaluate_checkpoint(Still(default.model, default.payload), clips, None, seed=0)
    assert not still.face_std >= MIN_STD_RATIO * synthetic_std


@pytest.mark.skipif(not SHARED.is_dir() and not os.environ.get("B2F_REQUIRE_ALL"),
                    reason="../shared/mocap (Bandai Namco dataset 1) is not beside this checkout")
def test_held_out_real_bodies_of_the_documented_split(default, synthetic_std, tmp_path):
    assert SHARED.is_dir(), f"{SHARED} missing"
    generate_body_world(SHARED, tmp_path / "w", seed=0, holdout_contents=BANDAI_HOLDOUT_CONTENTS,
                        holdout_styles=BANDAI_HOLDOUT_STYLES, progress=False)
    held = load_clip_set(tmp_path / "w" / "heldout")
    assert len(held) >= 40 and not set(held.names) & set(default.payload["extra"]["train_clips"])
    row = evaluate_checkpoint(default, held, clip_labels(tmp_path / "w" / "heldout", held), seed=0)
    print("held-out real:", row)
    assert row.amplitude >= MIN_AMPLITUDE, row
    assert row.l2_aligned <= MAX_ALIGNED_OVER_DERANGED * row.l2_deranged, row
    assert row.face_std >= MIN_STD_RATIO * synthetic_std, (row.face_std, synthetic_std)
    assert row.ood_share <= MAX_OOD_SHARE, row
    assert row.style_closer >= 0.9, row
