"""The shipped, named style references (issue 37): a BVH-only user gets a face to take a style
from. Every registered reference loads as a face clip and, through the embedded default model
and converter, gives a walking body the face its name says; the names work in ``b2f style`` and
in a study's ``[style] reference``."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest

from b2f.arkit.converter import ArkitConverter
from b2f.arkit.names import ARKIT_NAMES
from b2f.inference.cli import style_main
from b2f.inference.face_generator import FaceGenerator
from b2f.inference.style_codes import load_embedding
from b2f.inference.style_references import (
    STYLE_REFERENCES,
    resolve_style_source,
    style_reference_path,
)
from b2f.mocap import import_motion
from b2f.mocap.cache import load_face_clip
from b2f.mocap.synthetic_bvh import make_bvh
from b2f.motion.features import face_features
from study.manifest.fields import Table
from study.stimuli.parse_style import parse_style

#: what each synthetic persona's face does most (ARKit channels, both sides averaged)
SIGNATURE = {"happy": ("mouthSmileLeft", "mouthSmileRight"), "sad": ("mouthFrownLeft", "mouthFrownRight"),
             "surprised": ("eyeWideLeft", "eyeWideRight")}


@pytest.fixture(scope="module")
def generated() -> dict[str, np.ndarray]:
    """Per shipped reference, the mean ARKit weights ``(51,)`` of the face the default model gives
    a 3-s synthetic walk-and-wave (a BVH body, no face of its own) in that style."""
    gen, conv = FaceGenerator.from_checkpoint(None), ArkitConverter.from_checkpoint(None)
    with tempfile.TemporaryDirectory() as tmp:
        bvh = Path(tmp) / "walk.bvh"
        bvh.write_text(make_bvh("cmu", fps=30, seconds=3.0).text)
        body = gen.body_input(import_motion(bvh))
    out = {}
    for name, ref in STYLE_REFERENCES.items():
        face = face_features(load_face_clip(ref.path))  # (U, 53)
        assert face.shape[0] >= 90 and np.abs(face).mean() > 0.01, name  # a face, not zeros
        out[name] = conv.convert(gen.generate(body, gen.style_embedding(face))).mean(axis=0)
    return out


def test_each_shipped_reference_gives_the_face_its_name_says(generated):
    assert len(generated) >= 3
    for name, channels in SIGNATURE.items():
        cols = [ARKIT_NAMES.index(c) for c in channels]
        score = {n: float(w[cols].mean()) for n, w in generated.items()}
        print(f"{'/'.join(channels)}: " + ", ".join(f"{n} {v:.2f}" for n, v in score.items()))
        others = max(v for n, v in score.items() if n != name)
        assert score[name] > 0.3 and score[name] > 3 * others, score


def test_names_work_in_b2f_style_and_in_the_study_file(tmp_path):
    out = tmp_path / "happy_code.npz"
    assert style_main(["embed", "--style", "happy", "--out", str(out)]) == 0
    code, meta = load_embedding(out)
    assert code.ndim == 1 and meta["source"] == str(style_reference_path("happy"))
    own = tmp_path / "happy"  # a file of that name in the working folder wins over the name
    own.write_text("x")
    assert resolve_style_source(own) == own and resolve_style_source("happy") == STYLE_REFERENCES["happy"].path
    ref = parse_style(Table({"reference": "sad"}, "style", tmp_path / "study.toml"))
    assert ref.kind == "clip" and ref.path == STYLE_REFERENCES["sad"].path
    with pytest.raises(ValueError, match=r"study.toml: \[style\] reference: unknown reference 'jolly'; shipped: happy"):
        parse_style(Table({"reference": "jolly"}, "style", tmp_path / "study.toml"))
    with pytest.raises(ValueError, match="unknown style reference 'jolly'"):
        style_reference_path("jolly")
