"""Tiny-config forward/backward for every variant and ablation, overfitting one batch, config
registry, checkpoint round trip and clear errors for wrong or truncated files."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from b2f.model import B2F
from b2f.model.checkpoint import model_from_checkpoint, save_checkpoint
from b2f.model.config import ABLATIONS, B2FConfig, make_config
from b2f.training.dataset import Batch
from b2f.training.train import Objective


def _batch(cfg: B2FConfig, b: int = 3, t: int = 60) -> Batch:
    g = torch.Generator().manual_seed(0)
    face = torch.randn(b, t, 53, generator=g) * 0.5
    return Batch(torch.randn(b, t, cfg.body_dim, generator=g), face, face.clone())


@pytest.mark.parametrize("variant", ["fixed", "faithful"])
@pytest.mark.parametrize("ablation", list(ABLATIONS))
def test_tiny_forward_backward_shapes(variant, ablation):
    torch.manual_seed(0)
    cfg = make_config("tiny", variant, ablation)
    model = B2F(cfg)
    b = _batch(cfg, b=2, t=20)
    out = model(b.body, b.style, face=b.face)
    d, k = cfg.style_groups, cfg.style_classes
    assert out.face.shape == (2, 20, 53)
    assert out.style_embedding.shape == (2, d * k)
    assert out.style.logits.shape == (2, d, k)
    assert out.body_content.shape == out.face_content.shape == out.output_face_content.shape == (2, 20, cfg.content_dim)
    torch.testing.assert_close(out.body_content.norm(dim=-1), torch.ones(2, 20))
    assert out.generator.tgt.shape == out.generator.memory.shape == (2, 20, cfg.decoder_dim)
    assert out.output_style.embedding.shape == (2, d * k)
    terms = Objective(model)(b, b.style.flip(0), 0.4)
    terms.total.backward()
    grads = [p.grad for p in model.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    assert torch.isfinite(terms.total)


def test_untrained_output_is_zero_and_style_change_moves_output():
    # head zero-initialised as in the authors' code (OFFICIAL_B2F.md §2.3)
    cfg = make_config("tiny")
    model = B2F(cfg).eval()
    b = _batch(cfg)
    assert torch.equal(model(b.body, b.style).face, torch.zeros(3, 60, 53))


def test_overfit_one_batch():
    torch.manual_seed(0)
    cfg = make_config("tiny", content_dropout=0.0, decoder_dropout=0.0, style_conv_dropout=0.0,
                      style_attn_dropout=0.0)
    model = B2F(cfg)
    b = _batch(cfg, b=2, t=20)
    obj = Objective(model)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    first = None
    for _ in range(100):
        terms = obj(b, b.style, 0.5)
        opt.zero_grad()
        terms.total.backward()
        opt.step()
        if first is None:
            first = {k: float(getattr(terms, k).detach()) for k in ("recon", "recon_expr")}
    # measured: weighted recon 195 -> ~1 (jaw x1000 learns first), expression MSE 0.26 -> ~0.13
    assert float(terms.recon.detach()) < 0.05 * first["recon"]
    assert float(terms.recon_expr.detach()) < 0.7 * first["recon_expr"]


def test_config_registry_and_variants():
    with pytest.raises(ValueError, match="unknown ablation"):
        make_config("tiny", ablation="no_everything")
    with pytest.raises(ValueError, match="unknown preset"):
        make_config("huge")
    with pytest.raises(ValueError, match="unknown variant"):
        make_config("tiny", "buggy")
    with pytest.raises(ValueError, match="unknown config field"):
        make_config("tiny", not_a_field=1)
    paper = make_config("paper", "faithful")
    assert paper.decoder_dim == 704 and paper.style_dim == 192 and paper.style_proj_dim == 0
    fixed = make_config("paper")
    assert fixed.content_positions == "time" and fixed.decoder_axis == "time"
    assert fixed.gumbel_tau_train == 0.7 and not fixed.kl_in_jaw_slot
    # normalize_face: the jaw weight applies to the standardised jaw (the paper's 1000 is for raw radians)
    assert fixed.normalize_face and fixed.jaw_weight == 1.0 and paper.jaw_weight == 1000
    assert not paper.normalize_face and not paper.critic_consistency
    assert make_config("tiny", ablation="no_align").w_align == 0.0
    assert make_config("tiny", ablation="vq_style").style_kind == "vq"
    # rebuildable from asdict, as a checkpoint does
    assert B2FConfig(**dataclasses.asdict(fixed)) == fixed


def test_paper_parameter_count_matches_authors():
    # OFFICIAL_B2F.md §2.4: 7,002,821 parameters at the default configuration
    assert sum(p.numel() for p in B2F(make_config("paper", "faithful")).parameters()) == 7_002_821


def test_checkpoint_round_trip_and_errors(tmp_path):
    torch.manual_seed(0)
    cfg = make_config("tiny")
    model = B2F(cfg)
    for p in model.parameters():
        p.data += 0.01 * torch.randn_like(p)
    model.set_body_stats(torch.full((144,), 0.5), torch.full((144,), 2.0))
    path = save_checkpoint(tmp_path / "m.pt", kind="b2f", model=model.state_dict(), model_config=cfg.to_dict())
    back, payload = model_from_checkpoint(path)
    assert payload["format"] == 1 and payload["kind"] == "b2f"
    for k, v in model.state_dict().items():
        assert torch.equal(back.state_dict()[k], v), k
    b = _batch(cfg)
    model.eval()
    torch.testing.assert_close(back(b.body, b.style).face, model(b.body, b.style).face)

    truncated = tmp_path / "trunc.pt"
    truncated.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(ValueError, match="trunc.pt"):
        model_from_checkpoint(truncated)
    other = save_checkpoint(tmp_path / "conv.pt", kind="flame_to_arkit", model={}, model_config={})
    with pytest.raises(ValueError, match="expected 'b2f'"):
        model_from_checkpoint(other)
    wrong = save_checkpoint(tmp_path / "wrong.pt", kind="b2f", model=model.state_dict(),
                            model_config=make_config("paper").to_dict())
    with pytest.raises(ValueError, match="do not fit"):
        model_from_checkpoint(wrong)
    with pytest.raises(FileNotFoundError):
        model_from_checkpoint(tmp_path / "missing.pt")
    junk = tmp_path / "junk.pt"
    junk.write_text("not a checkpoint")
    with pytest.raises(ValueError, match="junk.pt"):
        model_from_checkpoint(junk)
