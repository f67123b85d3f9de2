"""Training the FLAME->ARKit converter on synthetic pairs (``b2f train-arkit``)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from b2f.arkit.cli import main
from b2f.arkit.converter import ArkitConverter, ConverterConfig, build_converter, face53_to_flame103
from b2f.arkit.flame_map import arkit_to_flame, default_arkit_to_flame, flame_to_b2f_face
from b2f.arkit.names import ARKIT_INDEX
from b2f.arkit.training import (
    TrainSettings,
    converter_loss,
    evaluate,
    find_arkit_files,
    load_arkit_clip,
    make_pairs,
    split_files,
    train_converter,
)
from b2f.model.checkpoint import load_checkpoint


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    from b2f.synth import generate_world

    out = tmp_path_factory.mktemp("world")
    generate_world(out, 8, seed=5, duration_s=4.0, progress=False)
    return out


@pytest.fixture(scope="module")
def pairs(world):
    train_files, val_files = split_files(find_arkit_files(world), 0.25, seed=0)
    return (
        make_pairs([load_arkit_clip(f) for f in train_files]),
        make_pairs([load_arkit_clip(f) for f in val_files]),
    )


def test_loss_weights_the_chosen_mouth_channel():
    pred, target = torch.zeros(4, 51), torch.zeros(4, 51)
    target[:, ARKIT_INDEX["mouthClose"]] = 0.1
    # by hand: overall MSE = 0.01 / 51; mouth MSE = 0.01
    jaw = converter_loss(pred, target, ARKIT_INDEX["jawOpen"], 500.0)
    mouth = converter_loss(pred, target, ARKIT_INDEX["mouthClose"], 500.0)
    assert jaw.item() == pytest.approx(0.01 / 51)
    assert mouth.item() == pytest.approx(0.01 / 51 + 500 * 0.01)
    assert ARKIT_INDEX["jawOpen"] == 24 and ARKIT_INDEX["mouthClose"] == 26  # OFFICIAL_B2F.md §9
    with pytest.raises(ValueError, match="mouth channel"):
        TrainSettings(mouth_channel="tongueOut")


def test_pairs_follow_the_map(pairs):
    train, _ = pairs
    assert train.flame.shape == (len(train), 103) and train.arkit.shape == (len(train), 51)
    np.testing.assert_allclose(train.flame, arkit_to_flame(train.arkit), atol=1e-5)
    assert np.all(train.flame[:, 50:100] == 0)  # B2F layout: only 50 expression coefficients


@pytest.fixture(scope="module")
def trained(pairs):
    """Both architectures after the same 150 steps (seed 0), with their untrained errors."""
    train, val = pairs
    out = {}
    for arch in ("moe", "mlp"):
        torch.manual_seed(0)
        before = evaluate(build_converter(ConverterConfig(arch=arch)).eval(), val)
        res = train_converter(train, ConverterConfig(arch=arch), TrainSettings(steps=150, batch_size=128), val=val, progress=False)
        out[arch] = (before, res)
    return out


@pytest.mark.parametrize("arch", ["moe", "mlp"])
def test_training_reduces_round_trip_error(trained, arch):
    before, res = trained[arch]
    # measured: untrained ~0.16 (about the all-zero predictor) -> ~0.09 after 150 steps on 720 frames
    assert res.val["rmse"] < 0.65 * before["rmse"], (before, res.val)
    assert res.history[-1]["loss"] < res.history[0]["loss"]
    assert not res.model.training


def test_moe_not_worse_than_mlp_on_round_trip(trained):
    # measured here on generator-version-1 worlds (seeds 0/1/2): MoE/MLP held-out RMSE
    # 0.942 / 0.957 / 0.983; on the version-2 world (faces from the cause detectors, more rules)
    # 1.04 at this test's short budget (0.0960 / 0.0923); at 3000 steps on 102 clips
    # (bench/bench_converter.py) 0.867 median on version 1. Not worse beyond that margin:
    moe, mlp = trained["moe"][1].val["rmse"], trained["mlp"][1].val["rmse"]
    assert moe < 1.08 * mlp, (moe, mlp)


def test_cli_writes_loadable_checkpoint(tmp_path, world):
    out = tmp_path / "conv.pt"
    code = main(["--data", str(world), "--out", str(out), "--steps", "30", "--batch-size", "128",
                 "--mouth-weight-channel", "mouthClose", "--device", "cpu"])  # fmt: skip
    assert code == 0
    ckpt = load_checkpoint(out, kind="flame_to_arkit")
    assert ckpt["extra"]["settings"]["mouth_channel"] == "mouthClose"
    assert ckpt["extra"]["matrix"] == "builtin" and ckpt["step"] == 30
    conv = ArkitConverter.from_checkpoint(out)
    face = flame_to_b2f_face(arkit_to_flame(load_arkit_clip(find_arkit_files(world)[0])))
    assert conv.convert(face).shape == (face.shape[0], 51)
    with pytest.raises(FileExistsError):
        main(["--data", str(world), "--out", str(out), "--steps", "1"])


def test_cli_user_matrix_and_arkit_folder(tmp_path, world):
    mat = tmp_path / "mat_final.npy"
    np.save(mat, default_arkit_to_flame() * 0.5)
    out = tmp_path / "conv.pt"
    assert main(["--arkit", str(world / "arkit"), "--matrix", str(mat), "--out", str(out),
                 "--epochs", "1", "--batch-size", "256", "--arch", "mlp", "--no-optimizer"]) == 0  # fmt: skip
    ckpt = load_checkpoint(out, kind="flame_to_arkit")
    assert ckpt["extra"]["matrix"] == str(mat) and ckpt["optimizer"] is None
    assert ckpt["model_config"]["arch"] == "mlp"
    bad = tmp_path / "bad_mat.npy"
    np.save(bad, np.zeros((103, 51)))
    with pytest.raises(ValueError, match="transposed"):
        main(["--data", str(world), "--matrix", str(bad), "--out", str(tmp_path / "x.pt"), "--steps", "1"])


def test_embedded_default_converter_round_trip(tmp_path):
    """The shipped ``b2f/data/default_arkit.pt`` inverts the built-in map on an unseen world.

    Threshold from ``bench/bench_converter.py`` / ``docs/converter.md`` (held-out RMSE of the
    shipped model ~0.02 ARKit units; an all-zero predictor scores ~0.17)."""
    from b2f.synth import generate_world

    world = tmp_path / "w"
    generate_world(world, 3, seed=99, duration_s=4.0, progress=False)
    conv = ArkitConverter.from_checkpoint(None)
    assert conv.info.get("val"), "the default checkpoint records its validation errors"
    arkit = np.concatenate([load_arkit_clip(f) for f in find_arkit_files(world)])
    face53 = flame_to_b2f_face(arkit_to_flame(arkit))
    np.testing.assert_array_equal(face53_to_flame103(face53), arkit_to_flame(arkit))
    pred = conv.convert(face53)
    rmse = float(np.sqrt(np.mean((pred - arkit) ** 2)))
    assert rmse < 0.05, rmse
