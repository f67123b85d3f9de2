"""Issue 35, points 2 and 6: a BEAT2 folder is a data set as it is (``smplxflame_30/``,
``train_test_split.csv``, speaker ids in file names) for ``b2f train`` / ``b2f evaluate``, tested on
the shipped recording cut into windows; every checkpoint argument accepts ``default``."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO_ROOT

from b2f.mocap.beat2 import heldout_names, is_beat2_root, parse_id, read_split, write_windows
from b2f.model.checkpoint import load_checkpoint
from b2f.training.dataset import load_clip_set
from b2f.training.split import clip_groups, dataset_split
from toolkit.cli import main as b2f

RECORDING = REPO_ROOT / "b2f" / "data" / "captured" / "2_scott_0_1_1.npz"


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("beat2")
    write_windows(RECORDING, out, seconds=6.0, test_fraction=0.25)
    return out


def test_windows_are_a_beat2_root_whose_test_part_is_the_last_quarter(root):
    assert is_beat2_root(root)
    split = read_split(root)
    assert list(split.values()) == ["train"] * 7 + ["test"] * 2
    z = np.load(RECORDING)
    w7 = np.load(root / "smplxflame_30" / "2_scott_0_1_1_w07.npz")
    first_test = int(round(1906 * 0.75))
    np.testing.assert_array_equal(w7["expressions"], z["expressions"][first_test:first_test + 180])
    assert w7["betas"].shape == (300,) and str(w7["gender"]) == "neutral"
    with pytest.raises(FileExistsError):
        write_windows(RECORDING, root)


def test_ids_speakers_and_hold_outs():
    ident = parse_id("12_zhao_1_3_3_w04")
    assert (ident.speaker, ident.name, ident.recording) == (12, "zhao", "12_zhao_1_3_3")
    names = ["2_scott_0_1_1", "2_scott_0_2_2", "4_lawrence_0_1_1"]
    assert heldout_names(".", names, by="speaker", holdout=("lawrence",)) == {"4_lawrence_0_1_1"}
    assert heldout_names(".", names, by="speaker", holdout=("2",)) == set(names[:2])
    assert heldout_names(".", names, by="recording", holdout=("2_scott_0_2_2",)) == {"2_scott_0_2_2"}
    with pytest.raises(ValueError, match="not a BEAT2 id"):
        parse_id("walk_01")


def test_a_bad_split_file_is_one_line_naming_it(tmp_path):
    (tmp_path / "smplxflame_30").mkdir()
    (tmp_path / "train_test_split.csv").write_text("id,type\n2_scott_0_1_1,holiday\n")
    with pytest.raises(ValueError, match=r"train_test_split.csv: line 2: type 'holiday'"):
        read_split(tmp_path)


def test_the_clip_set_reads_faces_and_groups_windows_by_recording_and_speaker(root):
    clips = load_clip_set(root, "features", import_cache=root.parent / "cache")
    assert len(clips) == 9 and all(np.any(f) for f in clips.faces)
    assert set(clip_groups(clips.names, clips.paths, "source")) == {"recording:2_scott_0_1_1"}
    assert set(clip_groups(clips.names, clips.paths, "actor")) == {"speaker:2"}
    train, held = dataset_split(clips.names, clips.paths)
    assert [clips.names[i] for i in held] == ["2_scott_0_1_1_w07", "2_scott_0_1_1_w08"]
    assert len(train) == 7


def test_train_and_evaluate_on_the_beat2_root_and_ckpt_default(root, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("B2F_CACHE_DIR", str(root.parent / "cache"))
    run = tmp_path / "run"
    assert b2f(["train", "--data", str(root), "--out", str(run), "--init-from", "default", "--holdout-by", "split",
                "--steps", "2", "--batch-size", "4", "--ckpt-every", "2", "--threads", "1"]) == 0
    extra = load_checkpoint(run / "final.pt")["extra"]
    assert sorted(extra["heldout_clips"]) == ["2_scott_0_1_1_w07", "2_scott_0_1_1_w08"]
    capsys.readouterr()
    table = tmp_path / "eval.csv"
    assert b2f(["evaluate", "--ckpt", "default", "--ckpt", str(run / "final.pt"), "--data", str(root),
                "--fit-data", str(root), "--csv", str(table)]) == 0
    with table.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert rows[0]["checkpoint"] == "default" and float(rows[0]["l2_aligned"]) > 0.1  # a real face, not zero
    assert any(r["checkpoint"] == str(run / "final.pt") and r["clips"] == "2" for r in rows)
    assert b2f(["generate", "--ckpt", "default", "--body", str(root / "smplxflame_30" / "2_scott_0_1_1_w07.npz"),
                "--style", str(root / "smplxflame_30" / "2_scott_0_1_1_w00.npz"), "--out", str(tmp_path / "f.npz")]) == 0
    # the shipped captured checkpoint: its anchor is fit on its own 7 training windows, found in the root
    assert b2f(["evaluate", "--ckpt", "captured", "--data", str(root), "--split", "heldout", "--csv", str(table)]) == 0
    with table.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["clips"] for r in rows] == ["2", "2"]
    assert "7 training recordings" in rows[1]["checkpoint"]
    assert float(rows[0]["l2_aligned"]) < float(rows[1]["l2_aligned"])  # B2F beats the ridge (docs/model.md)
    assert b2f(["evaluate", "--ckpt", "nonesuch.pt", "--data", str(root)]) == 2
    assert "nonesuch.pt" in capsys.readouterr().err
