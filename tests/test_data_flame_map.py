"""ARKit -> FLAME linear map: built-in default and user files in EMAGE's mat_final.npy format."""

from __future__ import annotations

import numpy as np
import pytest

from b2f.arkit.flame_map import (
    JAW_OPEN_RAD,
    arkit_to_flame,
    default_arkit_to_flame,
    flame_to_b2f_face,
    load_arkit_to_flame,
)
from b2f.arkit.names import ARKIT_INDEX


def test_default_map_is_fixed_injective_and_jaw_open_rotates_x():
    m = default_arkit_to_flame()
    assert m.shape == (51, 103) and m.dtype == np.float32
    np.testing.assert_array_equal(m, default_arkit_to_flame())  # seeded, deterministic
    assert np.linalg.matrix_rank(m.astype(np.float64)) == 51
    assert not m[:, 50:100].any()  # B2F uses expression 0..49 only
    a = np.zeros((1, 51), np.float32)
    a[0, ARKIT_INDEX["jawOpen"]] = 1.0
    flame = arkit_to_flame(a, m)
    np.testing.assert_allclose(flame[0, 100:], [JAW_OPEN_RAD, 0.0, 0.0])
    face = flame_to_b2f_face(flame)
    assert face.shape == (1, 53)
    np.testing.assert_allclose(face[0, 50:], [JAW_OPEN_RAD, 0.0, 0.0])


def test_user_matrix_file(tmp_path):
    m = np.random.default_rng(0).normal(size=(51, 103))
    np.save(tmp_path / "mat_final.npy", m)
    got = load_arkit_to_flame(tmp_path / "mat_final.npy")
    np.testing.assert_allclose(got, m.astype(np.float32))
    x = np.random.default_rng(1).random((7, 51))
    np.testing.assert_allclose(
        arkit_to_flame(x, got), (x @ m).astype(np.float32), rtol=1e-5, atol=1e-5
    )


def test_bad_matrix_files(tmp_path):
    np.save(tmp_path / "t.npy", np.zeros((103, 51)))
    with pytest.raises(ValueError, match=r"t\.npy.*\(51, 103\).*transposed"):
        load_arkit_to_flame(tmp_path / "t.npy")
    np.save(tmp_path / "n.npy", np.full((51, 103), np.nan))
    with pytest.raises(ValueError, match="finite"):
        load_arkit_to_flame(tmp_path / "n.npy")
    with pytest.raises(FileNotFoundError):
        load_arkit_to_flame(tmp_path / "missing.npy")
    with pytest.raises(ValueError, match="last dimension 51"):
        arkit_to_flame(np.zeros((3, 52)))
