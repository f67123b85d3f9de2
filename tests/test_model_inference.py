"""Windowed whole-sequence generation, streaming vs offline, style tools, and the generate /
style CLIs (on a randomly perturbed tiny model; learning is tested in test_model_learning)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from b2f.inference.face_generator import (
    FaceGenerator,
    blend_weights,
    generate_sequence,
    window_starts,
)
from b2f.inference.streaming import StreamingGenerator
from b2f.inference.style_codes import (
    interpolate,
    load_embedding,
    perturb,
    save_embedding,
    transition,
)
from b2f.model import B2F
from b2f.model.checkpoint import save_checkpoint
from b2f.model.config import make_config


def _model(variant: str = "fixed") -> B2F:
    torch.manual_seed(0)
    m = B2F(make_config("tiny", variant))
    for p in m.parameters():
        p.data += 0.05 * torch.randn_like(p)
    return m.eval()


def _code(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    code = np.zeros((12, 16), np.float32)
    code[np.arange(12), rng.integers(0, 16, 12)] = 1
    return code.reshape(-1)


def test_window_starts_and_weights_cover_everything():
    assert window_starts(50, 90, 30) == [0]
    s = window_starts(200, 90, 30)
    assert s[0] == 0 and s[-1] == 110 and all(b - a <= 60 for a, b in zip(s, s[1:], strict=False))
    w = blend_weights(90, 30, first=False, last=False)
    assert w.min() > 0 and w[45] == 1.0 and w[0] < w[29]


def test_long_sequence_windowed_generation_is_bounded_and_consistent():
    m = _model()
    rng = np.random.default_rng(0)
    body = rng.normal(size=(5000, 144)).astype(np.float32)
    face = generate_sequence(m, body, _code())
    assert face.shape == (5000, 53) and np.isfinite(face).all()
    # away from overlaps each frame equals a plain forward of its window
    with torch.no_grad():
        ref = m(torch.from_numpy(body[:90])[None], style_embedding=torch.from_numpy(_code())[None]).face[0].numpy()
    np.testing.assert_allclose(face[:60], ref[:60], atol=1e-5)
    # a short sequence is one forward; window=0 is the authors' whole-sequence mode
    short = generate_sequence(m, body[:70], _code(), window=0)
    with torch.no_grad():
        whole = m(torch.from_numpy(body[:70])[None], style_embedding=torch.from_numpy(_code())[None]).face[0].numpy()
    np.testing.assert_allclose(short, whole, atol=1e-5)


@pytest.mark.parametrize("variant, window", [("fixed", 50), ("faithful", 50), ("fixed", 90)])
def test_streaming_equals_offline_last_frame(variant, window):
    m = _model(variant)
    body = np.random.default_rng(1).normal(size=(window + 12, 144)).astype(np.float32)
    stream = StreamingGenerator(m, _code(), window=window).run(body)
    e = torch.from_numpy(_code())[None]
    with torch.no_grad():
        ref = np.stack([m(torch.from_numpy(body[max(0, t - window + 1):t + 1])[None], style_embedding=e).face[0, -1].numpy()
                        for t in range(len(body))])
    np.testing.assert_allclose(stream, ref, atol=2e-5)


def test_faithful_b1_decoder_is_per_frame():
    # authors' decoder at B=1 (OFFICIAL_B2F.md §2.3): the first 10 frames alone = in the sequence
    m = _model("faithful")
    body = torch.from_numpy(np.random.default_rng(2).normal(size=(1, 40, 144)).astype(np.float32))
    e = torch.from_numpy(_code())[None]
    with torch.no_grad():
        content = m.encode_body(body)
        full = m.generator(content, e).face
        part = m.generator(content[:, :10], e).face
    torch.testing.assert_close(part, full[:, :10], atol=1e-5, rtol=1e-4)


def test_style_tools(tmp_path):
    a, b = _code(0), _code(1)
    np.testing.assert_array_equal(interpolate(a, b, 0.0), a)
    np.testing.assert_allclose(interpolate(a, b, 0.25), 0.75 * a + 0.25 * b)
    with pytest.raises(ValueError):
        interpolate(a, b, 1.5)
    tr = transition(a, b, 100, 20, 60)
    np.testing.assert_array_equal(tr[:21], np.repeat(a[None], 21, 0))
    np.testing.assert_array_equal(tr[60:], np.repeat(b[None], 40, 0))
    np.testing.assert_allclose(tr[40], 0.5 * a + 0.5 * b)
    new, changed = perturb(a, 3, rng=0)
    assert len(changed) == 3
    diff = (new.reshape(12, 16).argmax(1) != a.reshape(12, 16).argmax(1))
    assert diff.sum() == 3 and set(np.flatnonzero(diff)) == set(changed)
    assert set(np.unique(new)) == {0.0, 1.0}
    p = save_embedding(tmp_path / "e.npz", a, {"source": "x"})
    back, meta = load_embedding(p)
    np.testing.assert_array_equal(back, a)
    assert meta == {"source": "x"}


@pytest.fixture(scope="module")
def ckpt_and_clips(tmp_path_factory):
    from b2f.synth import generate_world

    root = tmp_path_factory.mktemp("gen")
    generate_world(root / "world", n_clips=2, seed=5, duration_s=4.0, progress=False)
    m = _model()
    ck = save_checkpoint(root / "m.pt", kind="b2f", model=m.state_dict(), model_config=m.cfg.to_dict())
    clips = sorted((root / "world" / "motion_data").rglob("*.npy"))
    return ck, clips


def test_generate_cli_writes_the_documented_npz(ckpt_and_clips, tmp_path):
    from toolkit.cli import main

    ck, clips = ckpt_and_clips
    out = tmp_path / "face.npz"
    assert main(["generate", "--ckpt", str(ck), "--body", str(clips[0]), "--style", str(clips[1]),
                 "--out", str(out)]) == 0
    with np.load(out) as z:
        assert z["expression"].shape == (120, 50) and z["jaw"].shape == (120, 3)
        assert z["expression"].dtype == np.float32 and int(z["fps"]) == 30
        meta = json.loads(str(z["meta_json"]))
    assert meta["variant"] == "fixed" and len(meta["checkpoint_sha256"]) == 64
    assert {"style_source", "seed", "toolkit_version"} <= set(meta)
    # the same through the Python API
    gen = FaceGenerator.from_checkpoint(ck)
    from b2f.motion.features import clip_features
    from b2f.motion.motionx import load_clip

    body, _ = clip_features(load_clip(clips[0]))
    _, style = clip_features(load_clip(clips[1]))
    face = gen.generate(body, style)
    with np.load(out) as z:
        np.testing.assert_allclose(face[:, :50], z["expression"], atol=1e-6)
    assert main(["generate", "--ckpt", str(ck), "--body", str(tmp_path / "nope.npy"), "--style",
                 str(clips[1]), "--out", str(out)]) == 2


def test_style_cli_embed_interpolate_perturb(ckpt_and_clips, tmp_path):
    from toolkit.cli import main

    ck, clips = ckpt_and_clips
    e0, e1, mix, pert = (tmp_path / f"{n}.npz" for n in ("e0", "e1", "mix", "pert"))
    assert main(["style", "embed", "--ckpt", str(ck), "--style", str(clips[0]), "--out", str(e0)]) == 0
    assert main(["style", "embed", "--ckpt", str(ck), "--style", str(clips[1]), "--out", str(e1)]) == 0
    assert main(["style", "interpolate", "--ckpt", str(ck), str(e0), str(e1), "--ratio", "0.5", "--out", str(mix)]) == 0
    assert main(["style", "perturb", str(e0), "--k", "6", "--out", str(pert)]) == 0
    a, b, m, p = (load_embedding(x)[0] for x in (e0, e1, mix, pert))
    np.testing.assert_allclose(m, 0.5 * a + 0.5 * b)
    assert (p.reshape(12, 16).argmax(1) != a.reshape(12, 16).argmax(1)).sum() == 6
    # an embedding file works as --style for generate
    out = tmp_path / "f.npz"
    assert main(["generate", "--ckpt", str(ck), "--body", str(clips[0]), "--style", str(mix), "--out", str(out)]) == 0
