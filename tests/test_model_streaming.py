"""Streaming-exact causal model (``causal_window``): banded masks, the per-frame ring-cache stepper and its
parity with the full forward, StreamingGenerator on causal models, config and bad input."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from b2f.inference.streaming import StreamingGenerator
from b2f.model import B2F
from b2f.model.config import B2FConfig, config_from_dict, make_config
from b2f.model.layers import alibi_band_mask, alibi_slopes, biased_causal_mask
from b2f.model.stepper import CausalStepper


def _model(preset: str = "tiny", window: int = 8, seed: int = 0, **overrides) -> B2F:
    torch.manual_seed(seed)
    m = B2F(make_config(preset, "fixed", causal_window=window, **overrides))
    with torch.no_grad():
        for p in m.parameters():
            p.add_(0.05 * torch.randn_like(p))
        m.body_mean.normal_()
        m.body_std.uniform_(0.5, 2.0)
        m.generator.face_mean.normal_()
        m.generator.face_std.uniform_(0.5, 2.0)
    return m.eval()


def _code(cfg: B2FConfig, seed: int = 0) -> torch.Tensor:
    rng = np.random.default_rng(seed)
    code = np.zeros((cfg.style_groups, cfg.style_classes), np.float32)
    code[np.arange(cfg.style_groups), rng.integers(0, cfg.style_classes, cfg.style_groups)] = 1
    code = code.reshape(1, -1)
    if cfg.style_rest_face:  # F20: the reference's resting face (standard units) rides along
        code = np.concatenate([code, rng.normal(0.0, 0.3, (1, cfg.face_dim)).astype(np.float32)], axis=1)
    return torch.from_numpy(code)


def _full(m: B2F, body: torch.Tensor, e: torch.Tensor) -> torch.Tensor:
    with torch.no_grad():
        return m(body[None], style_embedding=e).face[0]


def test_alibi_band_mask_by_hand():
    m = alibi_band_mask(4, 5, 3)
    s = alibi_slopes(4)
    assert m.shape == (4, 5, 5)
    assert m[1, 4, 4] == 0 and m[1, 4, 3] == -s[1] and m[1, 4, 2] == -2 * s[1]
    assert torch.isinf(m[:, 4, 1]).all() and torch.isinf(m[:, 0, 1]).all()  # too old / future
    b = biased_causal_mask(4, 70, 30, window=50)
    assert b[0, 69, 20] == -s[0] and torch.isinf(b[0, 69, 19]) and torch.isinf(b[0, 3, 4])
    assert torch.equal(biased_causal_mask(4, 70, 30), biased_causal_mask(4, 70, 30, window=0))


@pytest.mark.parametrize("preset, window, frames, overrides", [
    ("tiny", 8, 37, {}),
    ("tiny", 5, 23, {"decoder_layers": 2, "content_layers": 3}),
    ("tiny", 8, 37, {"body_z_limit": 0.8}),
    ("paper", 50, 130, {}),
])
def test_stepper_equals_full_forward(preset, window, frames, overrides):
    m = _model(preset, window, **overrides)
    e = _code(m.cfg)
    body = torch.from_numpy(np.random.default_rng(1).normal(size=(frames, m.cfg.body_dim)).astype(np.float32))
    ref = _full(m, body, e)
    st = CausalStepper(m, e)
    out = torch.stack([st.step(f).clone() for f in body])
    assert ref.abs().max() > 0.5  # a non-trivial output
    torch.testing.assert_close(out, ref, atol=1e-5, rtol=0)
    st.reset()  # a second stream starts afresh
    torch.testing.assert_close(torch.stack([st.step(f).clone() for f in body[:window + 3]]), ref[:window + 3],
                               atol=1e-5, rtol=0)


def test_body_z_limit_bounds_what_the_network_sees():
    m = _model("tiny", 8, body_z_limit=3.0)
    e = _code(m.cfg)
    body = torch.from_numpy(np.random.default_rng(7).normal(size=(20, m.cfg.body_dim)).astype(np.float32))
    side = torch.sign(body) * m.body_std
    far, farther = m.body_mean + 10 * side, m.body_mean + 1000 * side  # 10 / 1000 sigma out
    torch.testing.assert_close(_full(m, far, e), _full(m, farther, e))  # both clamped to +-3 sigma
    unbounded = _model("tiny", 8)
    assert not torch.allclose(_full(unbounded, far, e), _full(unbounded, farther, e))


def test_causal_model_is_causal_and_banded():
    m = _model("tiny", 6)  # 2 encoder layers + 1 decoder layer: receptive field 3 * 5 + 1 = 16
    e = _code(m.cfg)
    body = torch.randn(40, 144)
    ref = _full(m, body, e)
    future = body.clone()
    future[30:] += 1.0
    torch.testing.assert_close(_full(m, future, e)[:30], ref[:30], atol=0, rtol=0)
    old = body.clone()
    old[:24] += 1.0  # frame 39 sees frames 24..39 only
    changed = _full(m, old, e)
    torch.testing.assert_close(changed[39], ref[39], atol=1e-6, rtol=0)
    assert (changed[38] - ref[38]).abs().max() > 1e-4  # frame 38 sees frame 23


def test_causal_encoder_same_in_train_and_eval():
    # guards against the eval fast path of nn.TransformerEncoderLayer, which mishandles a
    # per-head float mask: with dropout off, training and eval forwards must agree
    m = _model("tiny", 8, content_dropout=0.0, decoder_dropout=0.0, style_conv_dropout=0.0,
               style_attn_dropout=0.0)
    body, e = torch.randn(2, 30, 144), _code(m.cfg).expand(2, -1)
    with torch.no_grad():
        ev = m(body, style_embedding=e).face
        m.train()
        tr = m(body, style_embedding=e).face
    torch.testing.assert_close(tr, ev, atol=1e-5, rtol=0)


def test_causal_model_trains():
    m = _model("tiny", 8).train()
    out = m(torch.randn(3, 20, 144), torch.randn(3, 20, 53), face=torch.randn(3, 20, 53))
    (out.face.square().mean() + out.face_content.sum() * 1e-3).backward()
    grads = [p.grad for p in m.body_encoder.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    assert any(g.abs().sum() > 0 for g in grads)


def test_streaming_generator_on_causal_model():
    m = _model("tiny", 10)
    e = _code(m.cfg)
    body = np.random.default_rng(3).normal(size=(45, 144)).astype(np.float32)
    ref = _full(m, torch.from_numpy(body), e).numpy()
    sg = StreamingGenerator(m, e[0].numpy())
    assert sg.window == 10
    sg.warmup()
    np.testing.assert_allclose(sg.run(body), ref, atol=1e-5, rtol=0)
    sg.reset()
    np.testing.assert_allclose(sg.run(body[:12]), ref[:12], atol=1e-5, rtol=0)
    with pytest.raises(ValueError, match="causal_window 10"):
        StreamingGenerator(m, e[0].numpy(), window=50)


def test_streaming_bad_input_is_a_clear_error():
    m = _model("tiny", 10)
    sg = StreamingGenerator(m, _code(m.cfg)[0].numpy())
    with pytest.raises(ValueError, match=r"body frame must be \(144,\)"):
        sg.push(np.zeros(143, np.float32))
    bad = np.zeros(144, np.float32)
    bad[3] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        sg.push(bad)
    with pytest.raises(ValueError, match="style embedding"):
        StreamingGenerator(m, np.zeros(5, np.float32))
    with pytest.raises(ValueError, match="causal model"):
        CausalStepper(B2F(make_config("tiny")), _code(m.cfg))


def test_causal_config_field():
    with pytest.raises(ValueError, match="fixed family"):
        make_config("tiny", "faithful", causal_window=50)
    with pytest.raises(ValueError, match="causal_window"):
        make_config("tiny", causal_window=-1)
    d = make_config("tiny").to_dict()
    assert d["causal_window"] == 0
    d.pop("causal_window")  # a checkpoint written before ``causal_window`` existed loads as the non-causal model
    assert config_from_dict(d).causal_window == 0
    assert dataclasses.replace(make_config("paper"), causal_window=90).causal_window == 90


def test_shipped_default_is_causal_and_streams_exactly():
    # the shipped default is the streaming-exact model (``causal_window`` 50, with the motion-amplitude term): its stream equals
    # its offline generation
    from b2f.inference.face_generator import DEFAULT_CHECKPOINT, generate_sequence
    from b2f.model.checkpoint import model_from_checkpoint

    model, _ = model_from_checkpoint(DEFAULT_CHECKPOINT)
    assert model.cfg.causal_window == 50 and model.cfg.w_motion > 0
    body = np.random.default_rng(0).normal(size=(140, 144)).astype(np.float32)
    code = _code(model.cfg)
    offline = generate_sequence(model, body, code[0].numpy())
    gen = StreamingGenerator(model, code[0].numpy(), window=50)
    streamed = np.stack([gen.push(f) for f in body])
    np.testing.assert_allclose(streamed, offline, atol=2e-5)


@pytest.mark.parametrize("preset, window, frames, overrides", [
    ("tiny", 8, 37, {}),
    ("tiny", 5, 23, {"decoder_layers": 2}),
    ("tiny", 8, 37, {"body_z_limit": 0.8}),
    ("paper", 50, 130, {}),
])
def test_onnx_backend_equals_full_forward_and_torch(preset, window, frames, overrides):
    from b2f.inference.streaming_onnx import OnnxStepper

    m = _model(preset, window, seed=2, **overrides)
    e = _code(m.cfg, 1)
    body = torch.from_numpy(np.random.default_rng(4).normal(size=(frames, m.cfg.body_dim)).astype(np.float32))
    ref = _full(m, body, e).numpy()
    onnx_step, torch_step = OnnxStepper(m, e), CausalStepper(m, e)
    out = np.stack([onnx_step.step(f).copy() for f in body])
    same = np.stack([torch_step.step(f).numpy().copy() for f in body])
    np.testing.assert_allclose(out, ref, atol=1e-5, rtol=0)
    np.testing.assert_allclose(out, same, atol=1e-5, rtol=0)
    onnx_step.reset()
    np.testing.assert_allclose(np.stack([onnx_step.step(f).copy() for f in body[:window + 2]]), ref[:window + 2],
                               atol=1e-5, rtol=0)


def test_streaming_generator_backends():
    m = _model("tiny", 6)
    code = _code(m.cfg)[0].numpy()
    body = np.random.default_rng(5).normal(size=(20, 144)).astype(np.float32)
    a = StreamingGenerator(m, code, backend="onnx", threads=1).run(body)
    np.testing.assert_allclose(a, StreamingGenerator(m, code).run(body), atol=1e-5, rtol=0)
    with pytest.raises(ValueError, match="unknown backend"):
        StreamingGenerator(m, code, backend="tensorrt")
    with pytest.raises(ValueError, match="needs a causal model"):
        StreamingGenerator(B2F(make_config("tiny")).eval(), code, backend="onnx")


def test_whole_sequence_generation_of_a_causal_model_is_exact():
    # chunks with the receptive field as context equal one forward over the whole sequence
    from b2f.inference import face_generator as inference

    m = _model("tiny", window=8)
    assert inference.receptive_field(m.cfg) == 3 * 7
    body = torch.randn(230, 144)
    e = _code(m.cfg)
    full = _full(m, body, e).numpy()
    got = inference._generate_causal(m, body.numpy(), e[0].numpy(), torch.device("cpu"), chunk=50)
    np.testing.assert_allclose(got, full, atol=2e-5)
    got = inference.generate_sequence(m, body.numpy(), e[0].numpy())  # the default entry point
    np.testing.assert_allclose(got, full, atol=2e-5)
    # one frame too little context is not exact: the receptive field is not overstated
    short = inference._generate_causal(m, body.numpy(), e[0].numpy(), torch.device("cpu"), chunk=50,
                                       context=inference.receptive_field(m.cfg) - 1)
    assert np.abs(short - full).max() > 1e-4
