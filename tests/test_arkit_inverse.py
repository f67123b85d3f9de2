"""Issue 35, point 3: a captured face's ARKit weights by the exact inverse of its ARKit -> FLAME map
(bounded least squares into [0, 1], residual reported), and the embedded converter's range report."""

from __future__ import annotations

import numpy as np
import pytest

from b2f.arkit.captured import captured_arkit, map_image_range, range_report
from b2f.arkit.converter import ArkitConverter
from b2f.arkit.flame_map import default_arkit_to_flame
from b2f.arkit.inverse import arkit_from_flame
from b2f.motion.captured_face import CapturedFace


def _random_map(seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(0.0, 1.0, (51, 103)).astype(np.float32)


def test_a_random_non_negative_map_is_inverted_to_1e_4():
    rng = np.random.default_rng(1)
    m = _random_map()
    w = rng.uniform(0.0, 1.0, (200, 51))
    w[rng.uniform(size=w.shape) < 0.3] = 0.0  # many shapes off, as in speech
    w[:5, :3] = 1.0  # some at the upper bound
    inv = arkit_from_flame(w @ m, m)
    assert np.abs(inv.arkit - w).max() < 1e-4
    assert inv.residual.max() < 1e-4 and inv.arkit.dtype == np.float32


def test_a_face_outside_the_maps_image_is_bounded_and_its_residual_reported():
    m = _random_map(2)
    w = np.random.default_rng(3).uniform(0.0, 1.0, (20, 51))
    flame = w @ m
    flame[:4] *= -1.0  # needs negative weights: not an image of [0, 1]^51
    inv = arkit_from_flame(flame, m)
    assert inv.arkit.min() >= 0.0 and inv.arkit.max() <= 1.0
    assert (inv.relative[:4] > 0.1).all() and inv.relative[4:].max() < 1e-5
    assert "residual max" in inv.summary()


def test_the_inverse_checks_its_shapes():
    with pytest.raises(ValueError, match=r"must be \(51, 103\)"):
        arkit_from_flame(np.zeros((3, 103)), np.zeros((103, 51)))
    with pytest.raises(ValueError, match=r"FLAME face must be \(T, 103\)"):
        arkit_from_flame(np.zeros((3, 53)), _random_map())


def test_a_truth_side_uses_the_inverse_with_a_map_and_the_converter_without():
    m = default_arkit_to_flame()
    w = np.random.default_rng(4).uniform(0.0, 1.0, (30, 51)).astype(np.float32)
    flame = w @ m
    capture = CapturedFace(flame[:, :100], flame[:, 100:], np.zeros((30, 6)))
    face53 = np.concatenate([flame[:, :50], flame[:, 100:]], axis=1)
    conv = ArkitConverter.from_checkpoint(None)
    exact = captured_arkit(face53, capture, conv, m)
    assert exact.method == "inverse" and np.abs(exact.arkit - w).max() < 1e-4
    stand_in = captured_arkit(face53, capture, conv)
    assert stand_in.method == "converter" and "embedded converter" in stand_in.note
    assert stand_in.arkit.min() >= 0.0 and stand_in.arkit.max() <= 1.0


def test_the_range_report_counts_components_outside_the_default_maps_image():
    lo, hi = map_image_range()
    w = np.random.default_rng(5).uniform(0.0, 1.0, (50, 51))
    inside = w @ default_arkit_to_flame()
    assert range_report(inside, lo, hi).outside.max() == 0.0
    outside = inside.copy()
    outside[:, 60] = 1.0  # components 50..99 are zero in the default map
    rep = range_report(outside, lo, hi)
    assert rep.outside[60] == 1.0 and rep.outside[:50].max() == 0.0
    assert "50-99 2%" in rep.summary()
