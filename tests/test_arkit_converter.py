"""Conformance of the FLAME->ARKit converter with the authors' released network.

Expected values come from ``../shared/reference/flame_to_arkit_official_io.pt`` (the authors'
converter run through their own classes, README.md §2 of the reference folder); the key table is
OFFICIAL_B2F.md §12.2.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
import torch

from b2f.arkit.converter import (
    ArkitConverter,
    ConverterConfig,
    FlameToArkit,
    build_converter,
    count_parameters,
    face53_to_flame103,
    load_official_converter,
    load_official_state_dict,
)
from b2f.arkit.names import ARKIT_NAMES
from b2f.official.unpickler import is_module_pickle, read_module_state_dict


@pytest.fixture(scope="module")
def io_ref(reference_dir):
    return torch.load(reference_dir / "flame_to_arkit_official_io.pt", map_location="cpu", weights_only=True)


@pytest.fixture(scope="module", params=["io_state_dict", "module_pickle"])
def official(request, reference_dir):
    name = {"io_state_dict": "flame_to_arkit_official_io.pt", "module_pickle": "flame_to_arkit_official.pt"}
    return load_official_converter(reference_dir / name[request.param])


def test_keys_and_shapes_match_official_table(io_ref):
    # OFFICIAL_B2F.md §12.2: 46 keys; our module must produce exactly the same names and shapes
    ours = FlameToArkit().state_dict()
    ref = io_ref["state_dict"]
    assert len(ref) == 46
    assert set(ours) == set(ref)
    for key, value in ref.items():
        assert tuple(ours[key].shape) == tuple(value.shape), key


def test_names_match_reference(io_ref):
    assert tuple(io_ref["arkit_names"]) == ARKIT_NAMES


def test_outputs_and_gating_reproduce_official(official, io_ref):
    x = io_ref["inputs"].clone()
    before = x.clone()
    with torch.no_grad():
        out = official.explain(x)
    # reference README §2: assert_close(ours(inputs.clone()), outputs, atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(out.arkit, io_ref["outputs"], atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(out.gating_weights, io_ref["gating_weights_8"], atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(out.gating_input, io_ref["gating_input_32"], atol=1e-5, rtol=1e-4)
    # the official forward scales the jaw in place; ours must leave the caller's tensor alone
    assert torch.equal(x, before)


def test_rows_one_at_a_time_match(official, io_ref):
    with torch.no_grad():
        rows = torch.cat([official(io_ref["inputs"][i : i + 1]) for i in range(16)])
    torch.testing.assert_close(rows, io_ref["outputs_batch1_each"], atol=1e-5, rtol=1e-4)


def test_reference_facts_hold(official, io_ref):
    # reference README §2 / OFFICIAL_B2F.md §9: raw outputs in [-0.070, 0.848], 3.4 % below 0,
    # jaw-only input (row 1, 0.25 rad) gives jawOpen ~0.85
    with torch.no_grad():
        y = official(io_ref["inputs"].clone())
    lo, hi = io_ref["output_range"]
    assert y.min().item() == pytest.approx(lo, abs=1e-5)
    assert y.max().item() == pytest.approx(hi, abs=1e-5)
    assert ((y < 0) | (y > 1)).float().mean().item() == pytest.approx(io_ref["fraction_outside_0_1"], abs=1e-6)
    assert y[1, ARKIT_NAMES.index("jawOpen")].item() == pytest.approx(0.85, abs=0.01)


def test_safe_pickle_reader_runs_no_foreign_code(reference_dir, io_ref):
    path = reference_dir / "flame_to_arkit_official.pt"
    assert is_module_pickle(path)
    assert not is_module_pickle(reference_dir / "flame_to_arkit_official_io.pt")
    state = read_module_state_dict(path)
    assert set(state) == set(io_ref["state_dict"])
    for key, value in io_ref["state_dict"].items():
        assert torch.equal(state[key], value), key
    # the authors' package was never imported (it is not on sys.path; the stubs stand in for it)
    assert not any(name == "training" or name.startswith("training.") for name in sys.modules)
    # and torch's own loader refuses the file in safe mode, which is why the reader exists
    with pytest.raises(Exception):  # noqa: B017 - torch raises UnpicklingError subclasses
        torch.load(path, weights_only=True)


def test_plain_state_dict_file_loads(tmp_path, io_ref):
    path = tmp_path / "plain.pt"
    torch.save(io_ref["state_dict"], path)
    state = load_official_state_dict(path)
    assert set(state) == set(io_ref["state_dict"])


def test_bad_files_raise_value_error(tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="bad.pt"):
        load_official_converter(bad)
    other = tmp_path / "other.pt"
    torch.save({"a": torch.zeros(2)}, other)
    with pytest.raises(ValueError, match="no FLAME->ARKit"):
        load_official_converter(other)
    with pytest.raises(FileNotFoundError):
        load_official_converter(tmp_path / "missing.pt")


def test_high_level_convert_pads_like_official_export(reference_dir, io_ref):
    conv = ArkitConverter.from_checkpoint(reference_dir / "flame_to_arkit_official_io.pt")
    # rows 8..15 have expr[50:100] == 0: exactly the layout a 53-dim B2F face takes (§8)
    flame = io_ref["inputs"][8:].numpy()
    face53 = np.concatenate([flame[:, :50], flame[:, 100:]], axis=1)
    np.testing.assert_array_equal(face53_to_flame103(face53), flame)
    raw = conv.convert_raw(face53)
    assert raw.shape == (8, 51) and raw.dtype == np.float32
    np.testing.assert_allclose(raw, io_ref["outputs"][8:].numpy(), atol=1e-5, rtol=1e-4)
    assert raw.min() < 0  # the official outputs go below 0: the clamp below is exercised
    arkit = conv.convert(face53)  # what stimuli, renders and exports get
    assert arkit.dtype == np.float32 and arkit.min() >= 0.0 and arkit.max() <= 1.0
    np.testing.assert_allclose(arkit, np.clip(raw, 0.0, 1.0), atol=0)
    with pytest.raises(ValueError, match="53"):
        conv.convert(np.zeros((4, 52)))


def test_default_converter_hands_out_weights_in_unit_range():
    # the embedded default on faces 3x beyond a generated face's scale: the network leaves [0, 1],
    # what every consumer gets from the converter (stimuli, renderer, exports) does not
    conv = ArkitConverter.from_checkpoint(None)
    face53 = 3.0 * np.random.default_rng(0).standard_normal((64, 53)).astype(np.float32)
    raw = conv.convert_raw(face53)
    assert raw.min() < 0.0 or raw.max() > 1.0  # the clamp is exercised
    arkit = conv.convert(face53)
    assert arkit.dtype == np.float32 and arkit.min() >= 0.0 and arkit.max() <= 1.0
    np.testing.assert_array_equal(arkit, np.clip(raw, 0.0, 1.0))
    np.testing.assert_array_equal(conv.convert_flame(face53_to_flame103(face53)), arkit)


def test_mlp_baseline_similar_size_and_shapes():
    moe, mlp = build_converter(ConverterConfig()), build_converter(ConverterConfig(arch="mlp"))
    assert count_parameters(moe) == 322_944  # §12.2 324,160 numbers minus 1,216 BN running stats
    assert abs(count_parameters(mlp) - count_parameters(moe)) / count_parameters(moe) < 0.02
    x = torch.randn(5, 103)
    assert mlp.eval()(x).shape == (5, 51)
    with pytest.raises(ValueError, match="arch"):
        ConverterConfig(arch="transformer")


def test_safe_reader_does_not_execute_a_hostile_pickle(tmp_path):
    import os
    import pickle
    import zipfile

    marker = tmp_path / "was_run"

    class Hostile:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    path = tmp_path / "evil.pt"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("evil/data.pkl", pickle.dumps(Hostile(), protocol=2))
        zf.writestr("evil/byteorder", "little")
    assert is_module_pickle(path)
    with pytest.raises(ValueError, match="evil.pt"):
        load_official_converter(path)
    assert not marker.exists()
