"""The ARKit face rig: each weight moves the feature it names, left/right independently, and
the six reference expressions render distinguishably (contact sheet through real OSMesa)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import require

from b2f.arkit.names import ARKIT_INDEX, N_ARKIT
from render.avatar.expressions import EXPRESSIONS, expression_weights
from render.avatar.face import FaceRig
from render.config import RenderConfig

C = RenderConfig()


@pytest.fixture(scope="module")
def rig():
    return FaceRig(C.skin, C.hair)


def _w(**weights) -> np.ndarray:
    w = np.zeros(N_ARKIT, dtype=np.float32)
    for k, v in weights.items():
        w[ARKIT_INDEX[k]] = v
    return w


def _piece(rig, w, name):
    return rig.vertices(w)[rig.piece(name)].astype(np.float64)


def _corners(lip):
    """y of the left-most (character's right, -x) and right-most (+x, left) lip points."""
    return lip[np.argmin(lip[:, 0]), 1], lip[np.argmax(lip[:, 0]), 1]


def test_neutral_is_all_zero_weights_and_shapes(rig):
    v = rig.vertices(np.zeros(N_ARKIT))
    assert v.shape == (rig.n_vertices, 3) and v.dtype == np.float32
    assert np.array_equal(v, rig.neutral)
    assert rig.faces.max() < rig.n_vertices and rig.colors.shape == (rig.n_vertices, 4)
    np.testing.assert_array_equal(rig.vertices(np.full(N_ARKIT, -1.0)), v)  # clipped to [0, 1]
    with pytest.raises(ValueError, match="51"):
        rig.vertices(np.zeros(52))


def test_mouth_corners_follow_smile_and_frown_per_side(rig):
    right0, left0 = _corners(_piece(rig, _w(), "lip_up"))
    right, left = _corners(_piece(rig, _w(mouthSmileLeft=1.0), "lip_up"))
    assert left > left0 + 0.008 and abs(right - right0) < 0.001  # (almost) only the character's left
    right, left = _corners(_piece(rig, _w(mouthFrownLeft=1.0, mouthFrownRight=1.0), "lip_up"))
    assert left < left0 - 0.008 and right < right0 - 0.008


def test_jaw_open_parts_the_lips_and_shows_the_mouth(rig):
    def gap(w):
        up, low = _piece(rig, w, "lip_up"), _piece(rig, w, "lip_low")
        mid = lambda p: p[np.abs(p[:, 0]) < 0.004, 1].mean()  # noqa: E731
        return mid(up) - mid(low)

    assert gap(_w(jawOpen=1.0)) > gap(_w()) + 0.025
    assert gap(_w(jawOpen=1.0, mouthClose=1.0)) < gap(_w(jawOpen=1.0)) - 0.02
    inside = _piece(rig, _w(jawOpen=1.0), "inside")
    assert np.ptp(inside[:, 1]) > 0.025  # the dark interior opens
    chin0 = _piece(rig, _w(), "skin")[:, 1].min()
    assert _piece(rig, _w(jawOpen=1.0), "skin")[:, 1].min() < chin0 - 0.02  # the chin drops


def test_lids_blink_and_widen_per_eye(rig):
    def lid_edge(w, sgn):
        return _piece(rig, w, f"lash{sgn}")[:, 1].mean()

    base_l, base_r = lid_edge(_w(), 1), lid_edge(_w(), -1)
    assert lid_edge(_w(eyeBlinkLeft=1.0), 1) < base_l - 0.008
    assert lid_edge(_w(eyeBlinkLeft=1.0), -1) == pytest.approx(base_r, abs=1e-9)
    assert lid_edge(_w(eyeWideRight=1.0), -1) > base_r + 0.004
    # blinking closes the eye: the lower lid's top meets the upper lid's edge
    w = _w(eyeBlinkLeft=1.0)
    lower_top = _piece(rig, w, "lid_lower1")[:, 1].max()
    assert lower_top > lid_edge(w, 1) - 0.002


def test_brows_raise_and_lower(rig):
    def inner_outer(w, sgn):
        b = _piece(rig, w, f"brow{sgn}")
        order = np.argsort(np.abs(b[:, 0]))
        return b[order[:6], 1].mean(), b[order[-6:], 1].mean()

    i0, o0 = inner_outer(_w(), 1)
    i1, o1 = inner_outer(_w(browInnerUp=1.0), 1)
    assert i1 > i0 + 0.01 and abs(o1 - o0) < 0.004
    i2, _ = inner_outer(_w(browDownLeft=1.0), 1)
    assert i2 < i0 - 0.008
    assert inner_outer(_w(browDownLeft=1.0), -1) == pytest.approx(inner_outer(_w(), -1))
    _, o3 = inner_outer(_w(browOuterUpRight=1.0), -1)
    assert o3 > inner_outer(_w(), -1)[1] + 0.01


def test_pucker_narrows_and_protrudes_puff_inflates(rig):
    lip0, lip1 = _piece(rig, _w(), "lip_up"), _piece(rig, _w(mouthPucker=1.0), "lip_up")
    assert np.ptp(lip1[:, 0]) < 0.75 * np.ptp(lip0[:, 0]) and lip1[:, 2].max() > lip0[:, 2].max() + 0.008
    wide = _piece(rig, _w(mouthStretchLeft=1.0, mouthStretchRight=1.0), "lip_up")
    assert np.ptp(wide[:, 0]) > 1.2 * np.ptp(lip0[:, 0])
    skin0, skin1 = _piece(rig, _w(), "skin"), _piece(rig, _w(cheekPuff=1.0), "skin")
    assert (skin1[:, 2] - skin0[:, 2]).max() > 0.01


def test_every_weight_moves_something(rig):
    neutral = rig.neutral
    gaze = {"eyeLookDownLeft", "eyeLookDownRight", "eyeLookInLeft", "eyeLookInRight", "eyeLookOutLeft",
            "eyeLookOutRight", "eyeLookUpLeft", "eyeLookUpRight"}  # fmt: skip
    for name, k in ARKIT_INDEX.items():
        w = np.zeros(N_ARKIT, np.float32)
        base = neutral
        if name == "mouthClose":  # ARKit: closes the lips over an open jaw, nothing on its own
            w[ARKIT_INDEX["jawOpen"]] = 1.0
            base = rig.vertices(w)
        w[k] = 1.0
        moved = np.abs(rig.vertices(w) - base).max()
        assert moved > (0.001 if name not in gaze else 0.0005), f"{name} moves nothing"


def test_reference_expressions_exist():
    assert list(EXPRESSIONS) == ["neutral", "happy", "sad", "angry", "surprised", "strained"]
    assert not expression_weights("neutral").any()
    with pytest.raises(ValueError, match="unknown expression"):
        expression_weights("bored")


@pytest.mark.requires_gl
def test_expression_sheet_tiles_differ_from_neutral(tmp_path, gl_ok):
    from PIL import Image

    from render.stimulus import render_expression_sheet

    tile = 96
    path = render_expression_sheet(tmp_path / "sheet.png", RenderConfig(), tile=tile)
    with Image.open(path) as im:
        sheet = np.asarray(im.convert("RGB")).astype(int)
    assert sheet.shape[1] == 6 * tile
    tiles = [sheet[:tile, k * tile : (k + 1) * tile] for k in range(6)]
    bg = np.array(C.inset_background) * 255
    assert (np.abs(tiles[0] - bg).sum(-1) > 30).mean() > 0.3  # the head fills the close-up
    for k in range(1, 6):
        changed = (np.abs(tiles[k] - tiles[0]).sum(-1) > 40).mean()
        assert changed > 0.01, f"{list(EXPRESSIONS)[k]} looks like neutral"


GOLDEN = Path(__file__).parent / "golden" / "render_expressions_64.png"


@pytest.mark.requires_gl
def test_expression_sheet_matches_the_golden_image(tmp_path, gl_ok):
    """A small golden contact sheet (64 px tiles) with a tolerance, as aitviewer's tests do; on
    failure the actual image and the difference are written to ``tmp_path``. Regenerate with
    ``B2F_UPDATE_GOLDEN=1`` after an intended change of the avatar's look."""
    from PIL import Image

    from render.stimulus import render_expression_sheet

    actual_path = render_expression_sheet(tmp_path / "actual.png", RenderConfig(), tile=64)
    with Image.open(actual_path) as im:
        actual = np.asarray(im.convert("RGB")).astype(np.int16)
    if os.environ.get("B2F_UPDATE_GOLDEN") == "1":
        GOLDEN.parent.mkdir(exist_ok=True)
        shutil.copyfile(actual_path, GOLDEN)
    require(GOLDEN.is_file(), f"golden image {GOLDEN} is missing")
    with Image.open(GOLDEN) as im:
        golden = np.asarray(im.convert("RGB")).astype(np.int16)
    assert actual.shape == golden.shape
    diff = np.abs(actual - golden).max(axis=-1)
    if diff.mean() > 1.5 or np.mean(diff > 48) > 0.01:
        Image.fromarray(np.clip(diff * 4, 0, 255).astype(np.uint8)).save(tmp_path / "diff.png")
        pytest.fail(f"contact sheet differs from {GOLDEN.name}: mean {diff.mean():.2f}, "
                    f"{100 * np.mean(diff > 48):.2f}% pixels off; see {tmp_path}")  # fmt: skip
