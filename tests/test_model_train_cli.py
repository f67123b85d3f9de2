"""``b2f train`` end to end on a small synthetic world: log, checkpoints, resume, errors."""

from __future__ import annotations

import csv

import pytest

from b2f.model.checkpoint import load_checkpoint
from toolkit.cli import main


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    from b2f.synth import generate_world

    root = tmp_path_factory.mktemp("trainworld") / "w"
    generate_world(root, n_clips=4, seed=2, duration_s=7.0, progress=False)
    return root


def test_train_resume_and_log(world, tmp_path):
    run = tmp_path / "run"
    args = ["train", "--data", str(world), "--out", str(run), "--preset", "tiny", "--holdout", "0",
            "--batch-size", "2", "--threads", "1", "--ckpt-every", "2"]
    assert main(args + ["--steps", "2"]) == 0
    first = load_checkpoint(run / "last.pt", kind="b2f")
    assert first["step"] == 2 and first["optimizer"] is not None
    assert load_checkpoint(run / "final.pt")["optimizer"] is None
    assert main(args + ["--steps", "2"]) == 2  # the run folder is taken without --resume
    assert main(args + ["--steps", "3", "--resume"]) == 0
    with open(run / "log.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["step"], r["update"]) for r in rows] == [("1", "A"), ("1", "B"), ("2", "A"), ("2", "B"),
                                                          ("3", "A"), ("3", "B")]
    assert {"recon", "align", "kl", "consi_content", "consi_style", "cross_content", "cross_style"} <= set(rows[0])
    assert load_checkpoint(run / "final.pt")["step"] == 3
    assert main(["train", "--data", str(tmp_path / "missing"), "--out", str(tmp_path / "r2")]) == 2
    with pytest.raises(SystemExit):
        main(["train", "--data", str(world), "--out", str(tmp_path / "r3"), "--ablation", "nope"])
