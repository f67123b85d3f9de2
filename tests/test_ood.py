"""Out-of-distribution reports (b2f.inference.ood): the measure, the generator's statistics, `b2f generate`'s
warning and record, the manifest's clip records, `b2f study check` and the audit's sentence."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest
from study_package_factory import write_package

from b2f.inference.face_generator import FaceGenerator
from b2f.inference.generate import generate_file
from b2f.inference.ood import describe, ood_report
from b2f.mocap import load_any_clip
from study.audit.ood import ood_line
from study.manifest.check import check_package
from study.manifest.reader import load_manifest

DATA = Path(__file__).parent / "data" / "bandai"


def test_ood_report_counts_values_beyond_four_sigma():
    mean, std = np.zeros(4), np.ones(4)
    body = np.zeros((10, 4))
    assert ood_report(body, mean, std).share == 0.0
    body[0, 2] = 5.0  # one value of 40 beyond 4 sigma
    body[3, 2] = -100.0
    r = ood_report(body, mean, std)
    assert r.share == pytest.approx(2 / 40) and r.max_z == pytest.approx(100.0) and r.worst_feature == 2
    assert r.out_of_range and "5.0 %" in describe(r) and "max 100 sigma" in describe(r)
    assert not ood_report(body[4:], mean, std).out_of_range


def test_generator_statistics_and_the_shipped_default_on_real_motion():
    gen = FaceGenerator.from_checkpoint(None)
    mean, std = gen.body_statistics()
    assert mean.shape == std.shape == (144,) and (std > 0).all()
    body = gen.body_input(load_any_clip(DATA / "dataset-1_byebye_angry_001.bvh"))
    # the shipped default was trained on real-body clips too (docs/model.md): this held-out
    # captured wave is in its range (the synthetic-only default saw 16 % of it beyond 4 sigma)
    assert gen.ood(body).share <= 0.02, gen.ood(body)


def test_generate_warns_and_records_ood(tmp_path, caplog, monkeypatch):
    style = tmp_path / "style.npy"
    from b2f.motion.motionx import save_clip
    from b2f.synth import synth_clip

    save_clip(synth_clip(3, 3.0, persona="happy").clip, style)
    narrow = FaceGenerator.from_checkpoint(None)
    narrow.model.body_std.mul_(0.01)  # a model that saw almost no variation: everything is out
    monkeypatch.setattr(FaceGenerator, "from_checkpoint", classmethod(lambda cls, path=None, device="cpu": narrow))
    with caplog.at_level(logging.WARNING):
        out = generate_file(None, DATA / "dataset-1_walk_normal_002.bvh", style, tmp_path / "face.npz")
    meta = json.loads(str(np.load(out)["meta_json"]))
    assert meta["ood"]["share"] > 0.5
    assert "dataset-1_walk_normal_002.bvh" in caplog.text and "beyond 4 sigma" in caplog.text


def _with_clip_records(root: Path, shares: dict[str, float]) -> None:
    m = json.loads((root / "manifest.json").read_text())
    clips = sorted({s["clip"] for s in m["stimuli"]})
    m["clips"] = {c: {"source": f"{c}.npy", "sha256": "0" * 64, "format": "motionx",
                      **({"ood": {"share": shares[c], "max_z": 40.0, "worst_feature": 3}} if c in shares else {})}
                  for c in clips}
    (root / "manifest.json").write_text(json.dumps(m, indent=1))


def test_check_and_audit_warn_for_clips_out_of_range(tmp_path, ffmpeg_exe):
    root = write_package(tmp_path / "pkg", ffmpeg_exe, clips=2, main_trials=2)
    _with_clip_records(root, {"clip_0": 0.17, "clip_1": 0.01})
    manifest = load_manifest(root)
    assert manifest.clips["clip_0"].ood["share"] == 0.17 and manifest.clips["clip_1"].ood["share"] == 0.01
    report = check_package(root, decode=False)
    warned = [w for w in report.warnings if "out of the model's range" in w]
    assert len(warned) == 1 and warned[0].startswith("clip clip_0 (clip_0.npy): 17.0 %")
    assert not report.problems
    line = ood_line({c: r.ood["share"] for c, r in manifest.clips.items() if r.ood})
    assert line.startswith("1 of 2 clips out of the model's range") and "clip_0 17 %" in line
    assert ood_line({"clip_1": 0.01}) == ""


def test_manifest_refuses_a_malformed_ood_record(tmp_path, ffmpeg_exe):
    root = write_package(tmp_path / "pkg", ffmpeg_exe, clips=2, main_trials=2)
    _with_clip_records(root, {})
    m = json.loads((root / "manifest.json").read_text())
    m["clips"]["clip_0"]["ood"] = {"share": "lots"}
    (root / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ValueError, match="clips.clip_0.ood.share"):
        load_manifest(root)
