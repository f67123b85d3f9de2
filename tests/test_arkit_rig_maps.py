"""Rig name tables (``b2f/data/rig_maps/*.csv``) and their loader."""

from __future__ import annotations

import numpy as np
import pytest

from b2f.arkit.names import ARKIT_NAMES_52
from b2f.arkit.rig_maps import available_rig_maps, load_rig_map


def test_shipped_maps_cover_all_52_shapes():
    assert {"cc4_extended", "cc3_actorcore"} <= set(available_rig_maps())
    for name in available_rig_maps():
        rig = load_rig_map(name)
        assert {src for src, _, _ in rig.rows} == set(ARKIT_NAMES_52), name


def test_cc3_actorcore_is_one_to_one_and_numbered():
    rig = load_rig_map("cc3_actorcore")
    assert len(rig.targets) == 52
    # the profile numbers its morphs A01..A52 (A01_Brow_Inner_Up ... A52_Tongue_Out)
    assert [t[:3] for t in rig.targets] == [f"A{i:02d}" for i in range(1, 53)]
    assert dict((s, t) for s, t, _ in rig.rows)["jawOpen"] == "A25_Jaw_Open"


def test_cc4_one_shape_drives_several_keys():
    rig = load_rig_map("cc4_extended")
    arkit = np.zeros((2, 51), np.float32)
    arkit[1, ARKIT_NAMES_52.index("browInnerUp")] = 0.7
    arkit[1, ARKIT_NAMES_52.index("jawOpen")] = 1.4  # out of range: clamped to 1
    values = rig.apply(arkit)
    t = {name: k for k, name in enumerate(rig.targets)}
    assert values.shape == (2, len(rig.targets))
    assert values[1, t["Brow_Raise_Inner_L"]] == pytest.approx(0.7)
    assert values[1, t["Brow_Raise_Inner_R"]] == pytest.approx(0.7)
    assert values[1, t["Jaw_Open"]] == 1.0
    assert values[0].sum() == 0.0


def test_user_map_file_and_errors(tmp_path):
    good = tmp_path / "mine.csv"
    good.write_text("# my rig\narkit,target,weight\njawOpen,MouthOpen,0.5\njawOpen,JawDrop,\n")
    rig = load_rig_map(good)
    assert rig.name == "mine" and rig.targets == ("MouthOpen", "JawDrop")
    arkit = np.zeros((1, 52), np.float32)
    arkit[0, ARKIT_NAMES_52.index("jawOpen")] = 0.8
    np.testing.assert_allclose(rig.apply(arkit), [[0.4, 0.8]])
    bad = tmp_path / "bad.csv"
    bad.write_text("arkit,target\njawOpn,X\n")
    with pytest.raises(ValueError, match=r"bad.csv:2: unknown ARKit shape 'jawOpn'"):
        load_rig_map(bad)
    with pytest.raises(FileNotFoundError, match="unknown rig map"):
        load_rig_map("no_such_rig")
