"""ACCEPTANCE: a short tiny training on ``b2f synth`` data learns what the paper claims.

(1) On held-out clips the ℓ2 error with the matching body is clearly lower than with a deranged
body and than a static mean face; (2) swapping the style reference moves the output's mean
expression toward the new reference's persona. The margins were set from measured runs
(docs/model.md, "Learning check") and are checked to fail for deliberately broken generators
(body ignored, style ignored).
"""

from __future__ import annotations

import numpy as np
import pytest

from b2f.dataset import load_clip_set
from b2f.evaluate import clip_labels, evaluate_checkpoint
from b2f.inference import FaceGenerator

STEPS = 150
#: required ratios / levels (measured at 150 steps: see docs/model.md)
MAX_ALIGNED_OVER_DERANGED = 0.97
MAX_ALIGNED_OVER_STATIC = 0.92
MIN_STYLE_SHIFT = 0.3
MIN_STYLE_CLOSER = 0.5


@pytest.fixture(scope="session")
def trained(tmp_path_factory):
    import torch

    from b2f.synth import generate_world
    from b2f.train import TrainConfig, train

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
    return gen, sub, clip_labels(root / "world", sub)


def test_training_log_and_checkpoint(trained):
    gen, sub, labels = trained
    assert len(sub) == 24 and all(lab is not None for lab in labels)
    assert gen.payload["step"] == STEPS and gen.payload["optimizer"] is None


def test_body_alignment_learned(trained):
    gen, sub, labels = trained
    row = evaluate_checkpoint(gen, sub, labels, seed=0)
    assert row.l2_aligned < MAX_ALIGNED_OVER_DERANGED * row.l2_deranged, row
    assert row.l2_aligned < MAX_ALIGNED_OVER_STATIC * row.l2_static, row


def test_style_reference_moves_style(trained):
    gen, sub, labels = trained
    row = evaluate_checkpoint(gen, sub, labels, seed=0)
    assert row.style_shift > MIN_STYLE_SHIFT, row
    assert row.style_closer > MIN_STYLE_CLOSER, row


def test_margins_reject_broken_generators(trained):
    gen, sub, labels = trained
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
