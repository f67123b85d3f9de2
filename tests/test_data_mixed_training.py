"""Training on several data folders: short captured clips as padded segments, balanced folders,
body statistics with a floor, refit when fine-tuning (b2f.training.dataset, b2f.training.train)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from b2f.model.network import STD_FLOOR_FRACTION, floored_std
from b2f.training import cli as train_cli
from b2f.training.dataset import (
    ClipSet,
    Segments,
    balance_segments,
    collate,
    make_segments,
    segment_sources,
)
from b2f.training.train import body_stats


def _clips(lengths: list[int], sources: list[int] | None = None) -> ClipSet:
    rng = np.random.default_rng(0)
    bodies = [rng.normal(size=(n, 144)).astype(np.float32) + k for k, n in enumerate(lengths)]
    faces = [np.full((n, 53), k, np.float32) for k, n in enumerate(lengths)]
    return ClipSet([f"c{k}" for k in range(len(lengths))], bodies, faces, [None] * len(lengths),
                   sources or [0] * len(lengths))


def test_short_clips_give_one_padded_segment_and_crops_stay_inside():
    clips = _clips([300, 120, 60])  # 60 frames: shorter than a crop, dropped
    seg = make_segments(clips)
    assert seg.valid.tolist() == [180, 180, 180, 120]
    assert seg.clip_index.tolist() == [0, 0, 0, 1]
    torch.testing.assert_close(seg.body[3, 119:], seg.body[3, 119:120].expand(61, -1))  # last frame repeated
    rng = np.random.default_rng(1)
    for _ in range(50):
        b = collate(seg, np.array([3, 3, 3]), rng, 60, 90)
        t = b.body.shape[1]
        # every crop of the short clip lies in its real frames: no repeated tail frame inside
        real = seg.body[3, :120]
        for row in b.body:
            start = int(torch.nonzero((real == row[0]).all(1))[0])
            assert start + t <= 120


def test_balanced_sources_and_equal_weight_statistics():
    clips = _clips([300] * 6 + [200], sources=[0] * 6 + [1])
    seg = make_segments(clips)
    src = segment_sources(seg, clips)
    assert torch.bincount(src).tolist() == [18, 1]
    bal = balance_segments(seg, src)
    assert torch.bincount(src[torch.cat([torch.arange(18), torch.full((5,), 18)])]).tolist() == [18, 5]
    assert len(bal) == 23 and int((bal.clip_index == 6).sum()) == 5  # repeated at most 5x
    counts = torch.bincount(src).float()
    mean_w, _ = body_stats(seg, 1.0 / counts[src])
    mean_u, _ = body_stats(seg)
    # clip k's bodies are offset by k: folder 0 (clips 0-5) averages 2.5, folder 1 (clip 6) 6
    assert float(mean_w.mean()) == pytest.approx((2.5 + 6.0) / 2, abs=0.05)
    assert float(mean_u.mean()) == pytest.approx((18 * 2.5 + 6.0) / 19, abs=0.05)


def test_source_weights_set_the_shares():
    src = torch.tensor([0] * 40 + [1] * 50 + [2] * 20)
    seg = Segments(torch.arange(110.0)[:, None, None], torch.zeros(110, 1, 1), torch.arange(110), None)
    equal = torch.bincount(src[balance_segments(seg, src).clip_index.long()]).tolist()
    assert equal == [40, 50, 40]  # each brought up to about the largest folder's 50
    shares = torch.bincount(src[balance_segments(seg, src, weights=(2, 1, 1)).clip_index.long()]).tolist()
    assert shares == [80, 50, 40]  # the first folder twice the second's, nothing dropped
    with pytest.raises(ValueError, match="3 data folders"):
        balance_segments(seg, src, weights=(1, 1))
    with pytest.raises(ValueError, match="positive"):
        balance_segments(seg, src, weights=(1, 0, 1))


def test_source_weights_flag_needs_balance(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        train_cli.main(["--data", str(tmp_path), "--data", str(tmp_path), "--out", str(tmp_path / "r"),
                        "--source-weights", "2,1"])
    assert exc.value.code == 2 and "--balance-sources" in capsys.readouterr().err


def test_std_floor_per_kind_of_feature():
    std = torch.ones(144)
    std[3] = 1e-6  # a rotation column nearly constant in the training data
    std[0] = 1e-5  # a position column
    out = floored_std(std)
    assert float(out[3]) == pytest.approx(STD_FLOOR_FRACTION) and float(out[0]) == pytest.approx(STD_FLOOR_FRACTION)
    assert torch.equal(out[1:3], std[1:3])


def test_cli_trains_on_two_folders_with_balance_and_refit(tmp_path):
    from pathlib import Path

    from b2f.inference.face_generator import DEFAULT_CHECKPOINT
    from b2f.model.checkpoint import load_checkpoint
    from b2f.synth import generate_world
    from b2f.synth.bodies import generate_body_world
    from toolkit.cli import main

    generate_world(tmp_path / "syn", 6, 3, duration_s=8.0, progress=False)
    generate_body_world(Path(__file__).parent / "data" / "bandai", tmp_path / "real", progress=False)
    out = tmp_path / "run"
    rc = main(["train", "--data", str(tmp_path / "syn"), "--data", str(tmp_path / "real" / "train"),
               "--out", str(out), "--steps", "2", "--batch-size", "4", "--holdout", "0", "--balance-sources",
               "--init-from", str(DEFAULT_CHECKPOINT), "--refit-body-stats", "--set", "body_z_limit=8"])
    assert rc == 0
    ck = load_checkpoint(out / "final.pt", kind="b2f")
    assert ck["model_config"]["body_z_limit"] == 8
    assert ck["extra"]["data"] == [str(tmp_path / "syn"), str(tmp_path / "real" / "train")]
    assert any(n.startswith("dataset-1_") for n in ck["extra"]["train_clips"])
    init = load_checkpoint(DEFAULT_CHECKPOINT, kind="b2f")
    assert ck["extra"]["body_std"] != init["extra"]["body_std"]  # refit on this data
