"""A run resumed from a mid-run checkpoint continues exactly (same next step, same weights)."""

from __future__ import annotations

import csv
import shutil

import pytest
import torch

from b2f.model.checkpoint import load_checkpoint, save_checkpoint
from b2f.training.train import TrainConfig, train

#: the shipped recipe's options (causal, motion term, bounded input, resting face), tiny batches
RECIPE = {"batch_size": 2, "causal_window": 20, "w_motion": 5.0, "body_z_limit": 8.0, "style_rest_face": True}


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    from b2f.synth import generate_world

    root = tmp_path_factory.mktemp("resume") / "w"
    generate_world(root, n_clips=4, seed=2, duration_s=7.0, progress=False)
    return root


def _cfg(world, out, **kw) -> TrainConfig:
    return TrainConfig(world, out, preset="tiny", steps=4, holdout=0.0, ckpt_every=2, seed=3,
                       overrides=dict(RECIPE), progress_bar=False, **kw)


def _weights(path) -> dict[str, torch.Tensor]:
    return load_checkpoint(path)["model"]


def _log(run) -> list[tuple[str, str, str]]:
    with open(run / "log.csv", newline="") as fh:
        return [(r["step"], r["update"], r["total"]) for r in csv.DictReader(fh)]


def test_resume_from_a_mid_run_checkpoint_is_exact(world, tmp_path):
    torch.set_num_threads(1)
    full = tmp_path / "full"
    train(_cfg(world, full))
    mid = load_checkpoint(full / "step_000002.pt")
    assert mid["step"] == 2 and mid["optimizer"] is not None and "rng" in mid["extra"]

    # a run stopped after step 2: its folder holds the mid-run checkpoint and a log that ran a step further
    part = tmp_path / "part"
    part.mkdir()
    shutil.copy(full / "step_000002.pt", part / "last.pt")
    rows = (full / "log.csv").read_text().splitlines()
    (part / "log.csv").write_text("\n".join(rows[:6]) + "\n")  # header + steps 1, 2 and step 3's A row
    train(_cfg(world, part, resume=True))
    a, b = _weights(full / "final.pt"), _weights(part / "final.pt")
    assert a.keys() == b.keys()
    for k in a:
        torch.testing.assert_close(b[k], a[k], rtol=0, atol=0, msg=k)
    assert _log(part) == _log(full)  # the rows past the checkpoint were dropped and written again
    assert load_checkpoint(part / "final.pt")["extra"]["train_seconds"] >= mid["extra"]["train_seconds"]

    # without the stored random state the dropout and Gumbel noise differ: the check above can fail
    ck = load_checkpoint(full / "step_000002.pt")
    ck["extra"].pop("rng")
    other = tmp_path / "norng"
    save_checkpoint(other / "last.pt", kind="b2f", model=ck["model"], model_config=ck["model_config"],
                    optimizer=ck["optimizer"], step=ck["step"], extra=ck["extra"])
    train(_cfg(world, other, resume=True))
    c = _weights(other / "final.pt")
    assert any(not torch.equal(a[k], c[k]) for k in a)


def test_resume_refuses_another_split(world, tmp_path):
    run = tmp_path / "run"
    train(TrainConfig(world, run, preset="tiny", steps=1, holdout=0.0, ckpt_every=1, overrides={"batch_size": 2},
                      progress_bar=False))
    with pytest.raises(ValueError, match="another split"):
        train(TrainConfig(world, run, preset="tiny", steps=2, holdout=0.25, ckpt_every=1,
                          overrides={"batch_size": 2}, progress_bar=False, resume=True))
