"""The resting-face path of the style code (F20, ``style_rest_face``): shapes, what it carries,
exact streaming, checkpoint round trip and generation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from b2f.inference.face_generator import FaceGenerator
from b2f.model import B2F
from b2f.model.checkpoint import save_checkpoint
from b2f.model.config import config_from_dict, make_config
from b2f.model.stepper import CausalStepper


def _model(**kw) -> B2F:
    torch.manual_seed(0)
    m = B2F(make_config("tiny", "fixed", causal_window=12, style_rest_face=True, **kw))
    m.set_face_stats(torch.linspace(-0.2, 0.3, 53), torch.linspace(0.05, 0.4, 53))
    return m.eval()


def test_code_carries_the_reference_resting_face():
    m = _model()
    cfg = m.cfg
    assert cfg.style_code_dim == cfg.style_dim + 53 and cfg.decoder_dim == cfg.style_proj_dim + cfg.content_dim
    ref = torch.randn(2, 40, 53) * 0.3 + 0.1
    with torch.no_grad():
        out = m(torch.randn(2, 30, 144), ref)
    emb = out.style_embedding
    assert emb.shape == (2, cfg.style_code_dim) and out.face.shape == (2, 30, 53)
    torch.testing.assert_close(emb[:, -53:], m.norm_face(ref).mean(1))
    assert torch.all(emb[:, : cfg.style_dim].sum(-1) == cfg.style_groups)  # the one-hot groups are unchanged
    # at initialisation (zero head, identity map) the face is the reference's resting face, still
    torch.testing.assert_close(out.face, ref.mean(1, keepdim=True).expand(-1, 30, -1), atol=1e-5, rtol=1e-5)
    # without the path the face is the training mean face instead
    torch.manual_seed(0)
    plain = B2F(make_config("tiny", "fixed", causal_window=12))
    plain.set_face_stats(m.generator.face_mean, m.generator.face_std)
    with torch.no_grad():
        face = plain.eval()(torch.randn(2, 30, 144), ref).face
    torch.testing.assert_close(face, m.generator.face_mean.expand(2, 30, -1))


def test_streaming_and_last_frame_are_exact():
    m = _model()
    with torch.no_grad():
        for p in (m.generator.head.weight, m.generator.rest_map.weight):
            p.add_(torch.randn_like(p) * 0.05)
        body = torch.randn(1, 30, 144)
        out = m(body, torch.randn(1, 25, 53))
        stepper = CausalStepper(m, out.style_embedding[0])
        streamed = torch.stack([stepper.step(body[0, t]).clone() for t in range(30)])
        last = m.generate_last(body, out.style_embedding)
    torch.testing.assert_close(streamed, out.face[0], atol=2e-5, rtol=1e-5)
    torch.testing.assert_close(last[0, 0], out.face[0, -1], atol=2e-5, rtol=1e-5)
    with pytest.raises(ValueError, match=f"\\({m.cfg.style_code_dim},\\)"):
        CausalStepper(m, out.style_embedding[0, : m.cfg.style_dim])


def test_saved_model_loads_and_generates(tmp_path):
    m = _model()
    path = save_checkpoint(tmp_path / "rest.pt", kind="b2f", model=m.state_dict(), model_config=m.cfg.to_dict())
    gen = FaceGenerator.from_checkpoint(path)
    assert gen.config.style_rest_face and "generator.rest_map.weight" in gen.model.state_dict()
    ref = np.random.default_rng(0).normal(0.1, 0.2, (50, 53)).astype(np.float32)
    face = gen.generate(np.random.default_rng(1).normal(size=(70, 144)).astype(np.float32), ref)
    assert face.shape == (70, 53)
    np.testing.assert_allclose(face.mean(0), ref.mean(0), atol=1e-4)  # untrained: the reference's resting face
    code = gen.style_embedding(ref)
    assert code.shape == (gen.config.style_code_dim,)


def test_option_is_off_for_old_configs_and_refused_for_faithful():
    d = make_config("tiny", "fixed").to_dict()
    d.pop("style_rest_face")
    assert config_from_dict(d).style_rest_face is False
    with pytest.raises(ValueError, match="style_rest_face"):
        make_config("tiny", "faithful", style_rest_face=True)


def test_perturbation_keeps_the_resting_face():
    from b2f.inference.style_codes import perturb

    m = _model()
    with torch.no_grad():
        code = m.encode_style(torch.randn(1, 30, 53)).embedding[0].numpy()
    new, changed = perturb(code, 3, m.cfg.style_groups, m.cfg.style_classes, rng=0)
    assert new.shape == code.shape and len(changed) == 3
    np.testing.assert_array_equal(new[m.cfg.style_dim:], code[m.cfg.style_dim:])
    assert (new[: m.cfg.style_dim] != code[: m.cfg.style_dim]).sum() == 6


def test_a_checkpoint_without_the_path_is_grafted_unchanged():
    from b2f.training.graft import can_graft_rest_face, graft_rest_face

    torch.manual_seed(1)
    plain = B2F(make_config("tiny", "fixed", causal_window=12))
    plain.set_face_stats(torch.linspace(-0.2, 0.3, 53), torch.linspace(0.05, 0.4, 53))
    with torch.no_grad():
        plain.generator.head.weight.add_(torch.randn_like(plain.generator.head.weight) * 0.05)
    ck = {"model": plain.state_dict(), "model_config": plain.cfg.to_dict()}
    grafted = _model()
    assert can_graft_rest_face(ck, grafted) and not can_graft_rest_face(ck, plain)
    graft_rest_face(grafted, ck, "plain.pt")
    body, ref = torch.randn(2, 30, 144), torch.randn(2, 25, 53) * 0.3 + 0.1
    with torch.no_grad():
        want, got = plain.eval()(body, ref).face, grafted.eval()(body, ref).face
    torch.testing.assert_close(got, want, atol=1e-6, rtol=1e-6)  # same faces at step 0
    assert not grafted.generator.rest_map.weight.detach().any()
    other = B2F(make_config("tiny", "fixed", causal_window=12, style_rest_face=True, decoder_ff=64))
    with pytest.raises(ValueError, match="plain.pt"):
        graft_rest_face(other, ck, "plain.pt")
