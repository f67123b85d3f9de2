"""ACCEPTANCE: a short tiny training on ``b2f synth`` data learns what the paper claims.

(1) On held-out clips the ℓ2 error with the matching body is well below that with a deranged
body and a static mean face; (2) the face moves (motion amplitude against the truth's); (3)
swapping the style reference moves the output's mean expression toward the new reference's
persona. Checked twice: on a 150-step training done here (session fixture), and on the shipped
default model over a freshly generated world it never saw, beside a ridge anchor fit on the
fixture's training clips. Margins sit below the values measured with the current recipe
(docs/model.md, "Measured results"), with headroom for a noisy machine, and are checked to fail
for deliberately broken generators: body ignored (aligned/deranged exactly 1), style ignored
(shift exactly 0) and a temporally smoothed face (amplitude collapses).
"""

from __future__ import annotations

import numpy as np
import pytest

from b2f.evaluation.evaluate import clip_labels, evaluate_checkpoint, ridge_generator
from b2f.inference.face_generator import FaceGenerator
from b2f.training.dataset import load_clip_set

STEPS = 150
#: required ratios / levels for the short training (generator-version-2 world, measured: aligned /
#: deranged 0.89, / static 0.61, amplitude 0.25, shift 0.99; the version-1 world gave 0.77, 0.61,
#: 0.44, 0.90: its faces had fewer causes, easier to pick up in 150 steps)
MAX_ALIGNED_OVER_DERANGED = 0.95
MAX_ALIGNED_OVER_STATIC = 0.75
MIN_STYLE_SHIFT = 0.5
MIN_AMPLITUDE = 0.15
#: ... and for the shipped default model on unseen clips (ridge: the anchor fit on the fixture's
#: training clips, scored on the same clips)
#: (measured: 0.86 x the ridge, aligned/deranged 0.42, amplitude 0.80, shift 1.00 with 100 % closer)
DEFAULT_MAX_OVER_RIDGE = 0.95
DEFAULT_MAX_RATIO = 0.45
DEFAULT_MIN_SHIFT = 0.7
DEFAULT_MIN_CLOSER = 0.9
#: issue 13's band: the default must move at least 0.8 x as much as the truth
DEFAULT_MIN_AMPLITUDE = 0.8


@pytest.fixture(scope="session")
def trained(tmp_path_factory):
    import torch

    from b2f.synth import generate_world
    from b2f.training.train import TrainConfig, train

    root = tmp_path_factory.mktemp("learning")
    generate_world(root / "world", n_clips=120, seed=11, progress=False)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # robust on a shared machine (2 threads oversubscribe under load)
    try:
        ckpt = train(TrainConfig(root / "world", root / "run", preset="tiny", steps=STEPS, seed=0,
                                 holdout=0.2, overrides={"batch_size": 16}, progress_bar=False))
    finally:
        torch.set_num_threads(threads)
    gen = FaceGenerator.from_checkpoint(ckpt)
    clips = load_clip_set(root / "world")
    held = set(gen.payload["extra"]["heldout_clips"])
    sub = clips.subset([i for i, n in enumerate(clips.names) if n in held])
    labels = clip_labels(root / "world", sub)
    train_part = clips.subset([i for i, n in enumerate(clips.names) if n not in held])
    other_world = root / "other"
    generate_world(other_world, n_clips=24, seed=12, progress=False)
    other = load_clip_set(other_world)
    row = evaluate_checkpoint(gen, sub, labels, seed=0)
    print("fixture:", row)
    return gen, sub, labels, row, other, clip_labels(other_world, other), train_part


def test_training_log_and_checkpoint(trained):
    gen, sub, labels = trained[:3]
    assert len(sub) == 24 and all(lab is not None for lab in labels)
    assert gen.payload["step"] == STEPS and gen.payload["optimizer"] is None


def test_body_alignment_learned(trained):
    row = trained[3]
    assert row.l2_aligned < MAX_ALIGNED_OVER_DERANGED * row.l2_deranged, row
    assert row.l2_aligned < MAX_ALIGNED_OVER_STATIC * row.l2_static, row


def test_style_reference_moves_style(trained):
    row = trained[3]
    assert row.style_shift > MIN_STYLE_SHIFT, row


def test_face_moves(trained):
    row = trained[3]
    assert row.amplitude > MIN_AMPLITUDE, row


def test_default_model_on_unseen_world(trained):
    # a world of another seed: the default model never saw its clips
    other, labels, train_part = trained[4:7]
    row = evaluate_checkpoint(FaceGenerator.from_checkpoint(None), other, labels, seed=0)
    ridge = evaluate_checkpoint(ridge_generator(train_part), other, labels, seed=0)
    print("default:", row, "\nridge:", ridge)
    assert row.l2_aligned < DEFAULT_MAX_OVER_RIDGE * ridge.l2_aligned, (row, ridge)
    assert row.l2_aligned < DEFAULT_MAX_RATIO * row.l2_deranged, row
    assert row.l2_aligned < DEFAULT_MAX_RATIO * row.l2_static, row
    assert row.amplitude > DEFAULT_MIN_AMPLITUDE, row
    assert row.style_shift > DEFAULT_MIN_SHIFT, row
    assert row.style_closer >= DEFAULT_MIN_CLOSER, row


def test_margins_reject_broken_generators(trained):
    gen, sub, labels = trained[:3]
    fixed_code = gen.style_embedding(sub.faces[0])

    class StyleIgnored(FaceGenerator):
        def _code(self, style):
            return fixed_code

    class BodyIgnored(FaceGenerator):
        def generate(self, body, style):
            return super().generate(np.zeros_like(body), style)

    s = evaluate_checkpoint(StyleIgnored(gen.model, gen.payload), sub, labels, seed=0)
    assert not s.style_shift > MIN_STYLE_SHIFT
    b = evaluate_checkpoint(BodyIgnored(gen.model, gen.payload), sub, labels, seed=0)
    assert not b.l2_aligned < MAX_ALIGNED_OVER_DERANGED * b.l2_deranged

    class Smoothed(FaceGenerator):  # a muted face: the output's mean over the whole clip
        def generate(self, body, style):
            out = super().generate(body, style)
            return np.repeat(out.mean(0, keepdims=True), len(out), axis=0)

    m = evaluate_checkpoint(Smoothed(gen.model, gen.payload), sub, labels, seed=0)
    assert not m.amplitude > MIN_AMPLITUDE
