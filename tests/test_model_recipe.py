"""The fixed variant's recipe fixes (docs/model.md): face standardisation, consistency
terms as fixed critics, the warm-up + cosine schedule, and loading checkpoints that predate them."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from b2f.model import B2F
from b2f.model.checkpoint import model_from_checkpoint, save_checkpoint
from b2f.model.config import LEGACY_FIELDS, config_from_dict, make_config
from b2f.training.cli import parse_overrides
from b2f.training.dataset import Batch
from b2f.training.train import Objective, lr_factor


def _batch(b: int = 3, t: int = 40) -> Batch:
    g = torch.Generator().manual_seed(0)
    face = torch.randn(b, t, 53, generator=g) * 0.2 + 0.1
    return Batch(torch.randn(b, t, 144, generator=g), face, face.clone())


def test_untrained_fixed_model_outputs_the_training_mean_face():
    cfg = make_config("tiny")
    model = B2F(cfg).eval()
    mean, std = torch.linspace(-0.5, 0.5, 53), torch.linspace(0.01, 0.3, 53)
    model.set_face_stats(mean, std)
    b = _batch()
    out = model(b.body, b.style).face
    torch.testing.assert_close(out, mean.expand(3, 40, 53))
    # the encoders see standardised faces, so a face at the mean is the zero input
    torch.testing.assert_close(model.norm_face(mean.expand(1, 4, 53)), torch.zeros(1, 4, 53))
    torch.testing.assert_close(model.denorm_face(model.norm_face(b.face)), b.face)


def test_reconstruction_is_measured_in_standard_units():
    from b2f.training.losses import recon_terms

    pred, target = torch.zeros(1, 2, 53), torch.zeros(1, 2, 53)
    target[..., 0] = 0.1  # one coefficient off by 0.1 ...
    scale = torch.ones(53)
    scale[0] = 0.1  # ... which is one of its standard deviations
    expr, jaw = recon_terms(pred, target, scale)
    assert float(expr) == pytest.approx(1.0 / 50)
    assert float(jaw) == 0.0


def _consistency_only(variant: str):
    torch.manual_seed(0)
    cfg = make_config("tiny", variant, w_recon=0.0, w_align=0.0, kl_max=0.0, kl_constant=0.0,
                      kl_in_jaw_slot=False)
    model = B2F(cfg)
    b = _batch()
    terms = Objective(model)(b, b.style.flip(0), 0.5)
    terms.total.backward()
    return model, terms


def test_consistency_terms_train_the_generator_not_the_critics():
    model, terms = _consistency_only("fixed")
    assert float(terms.consi_content.detach()) > 0 and float(terms.cross_style.detach()) > 0
    enc = list(model.face_encoder.parameters()) + list(model.style_encoder.parameters())
    assert all(p.grad is None or float(p.grad.abs().max()) == 0.0 for p in enc)
    gen = [p.grad for p in model.generator.parameters() if p.requires_grad]
    assert any(g is not None and float(g.abs().max()) > 0 for g in gen)


def test_faithful_consistency_still_trains_the_encoders():
    model, _ = _consistency_only("faithful")
    grads = [p.grad for p in model.face_encoder.parameters()]
    assert any(g is not None and float(g.abs().max()) > 0 for g in grads)


def test_lr_schedule():
    cfg = make_config("tiny")
    assert lr_factor(cfg, 0.0) < 0.05
    assert lr_factor(cfg, cfg.lr_warmup) == pytest.approx(1.0)
    assert lr_factor(cfg, 0.999) == pytest.approx(cfg.lr_final, abs=1e-3)
    values = [lr_factor(cfg, p / 100) for p in range(100)]
    peak = values.index(max(values))
    assert all(a <= b + 1e-12 for a, b in zip(values[:peak], values[1:peak + 1], strict=True))
    assert all(a >= b - 1e-12 for a, b in zip(values[peak:-1], values[peak + 1:], strict=True))
    assert lr_factor(make_config("tiny", lr_schedule="constant"), 0.3) == 1.0
    with pytest.raises(ValueError, match="lr_schedule"):
        make_config("tiny", lr_schedule="step")


def test_checkpoint_written_before_the_fixes_loads_as_it_was(tmp_path):
    legacy = make_config("tiny", **LEGACY_FIELDS)
    model = B2F(legacy)
    stored = {k: v for k, v in dataclasses.asdict(legacy).items() if k not in LEGACY_FIELDS}
    assert config_from_dict(stored) == legacy
    path = save_checkpoint(tmp_path / "old.pt", kind="b2f", model=model.state_dict(), model_config=stored)
    loaded, _ = model_from_checkpoint(path)
    assert not loaded.cfg.normalize_face and not loaded.cfg.critic_consistency
    assert "generator.face_std" not in loaded.state_dict()


def test_parse_overrides():
    assert parse_overrides(["lr=2e-3", "normalize_face=false", "lr_schedule=constant"]) == {
        "lr": 0.002, "normalize_face": False, "lr_schedule": "constant"}
    with pytest.raises(ValueError, match="FIELD=VALUE"):
        parse_overrides(["lr"])


def test_fine_tune_starts_from_the_checkpoint(tmp_path):
    from b2f.model.checkpoint import load_checkpoint
    from b2f.synth import generate_world
    from b2f.training.train import TrainConfig, train

    generate_world(tmp_path / "w", n_clips=12, seed=3, duration_s=6.0, progress=False)
    first = train(TrainConfig(tmp_path / "w", tmp_path / "a", steps=2, overrides={"batch_size": 4},
                              progress_bar=False))
    before = load_checkpoint(first, kind="b2f")
    # a legacy checkpoint's network (no face statistics) is rebuilt as it was, lr overridden
    tuned = train(TrainConfig(tmp_path / "w", tmp_path / "b", steps=1, init_from=first,
                              overrides={"batch_size": 4, "lr": 1e-5}, progress_bar=False))
    after = load_checkpoint(tuned, kind="b2f")
    assert after["model_config"] == {**before["model_config"], "lr": 1e-5, "batch_size": 4}
    # statistics kept from the initial checkpoint, weights moved only a little
    torch.testing.assert_close(after["model"]["generator.face_std"], before["model"]["generator.face_std"])
    w0, w1 = before["model"]["generator.head.weight"], after["model"]["generator.head.weight"]
    assert 0 < float((w1 - w0).abs().max()) < 1e-3
    legacy = make_config("tiny", **LEGACY_FIELDS)
    old = save_checkpoint(tmp_path / "old.pt", kind="b2f", model=B2F(legacy).state_dict(),
                          model_config={k: v for k, v in dataclasses.asdict(legacy).items() if k not in LEGACY_FIELDS})
    again = train(TrainConfig(tmp_path / "w", tmp_path / "c", steps=1, init_from=old,
                              overrides={"batch_size": 4}, progress_bar=False))
    assert not load_checkpoint(again, kind="b2f")["model_config"]["normalize_face"]
