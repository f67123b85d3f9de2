"""Issue 29: a study of four systems (default B2F, a second checkpoint, the ridge anchor, static)
with a tournament and an appropriateness experiment — built with real B2F, OSMesa and ffmpeg,
served from a real SQLite database, exported and analysed; plus the study file's errors and the
model observer's prediction. One tiny package per module (2 main clips of 1 s, 96 px sides)."""

from __future__ import annotations

import hashlib
import json
import random
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import require
from server_support import Walker, make_config, plan_of
from study_build_support import require_default_models

from study.manifest.check import check_package
from study.manifest.reader import load_manifest
from study.stimuli.builder import build_study
from study.stimuli.inputs import validate_inputs
from study.stimuli.study_file import load_study_config
from toolkit.cli import main as b2f

SYSTEMS = ["b2f", "b2f_v2", "anchor", "static"]
PLANTED = {"b2f": 3, "b2f_v2": 2, "anchor": 1, "static": 0}  # the simulated participants' order


def study_toml(world: Path, extra: str = "", appropriateness: str = '["b2f", "anchor"]') -> str:
    w = world / "motion_data" / "smplx_322" / "synthetic"
    return f"""
[study]
id = "systems"
title = "Four systems"
seed = 2

[clips]
paths = [{", ".join(f'"{w}/clip_0000{i}.npy"' for i in range(5))}]
main = 2
duration_s = 1.0

[style]
clip = "{w}/clip_00004.npy"

[systems.b2f]
checkpoint = "default"
[systems.b2f_v2]
checkpoint = "v2.pt"
[systems.anchor]
kind = "ridge"
world = "{world}"
[systems.static]
kind = "static"
{extra}
[[experiments]]
design = "tournament"
systems = {json.dumps(SYSTEMS)}

[[experiments]]
design = "appropriateness"
systems = {appropriateness}
derangement_seed = 4

[catch]
clips = 1
end_after_failures = 1

[presentation]
main_trials = 4
catch_trials = 1
seed = 5
resume_hours = 6
end_after_problems = 3

[texts.consent]
researcher = "Dr Test"
contact = "test@example.org"
approval = "T-1"

[render]
width = 96
height = 96
inset_size = 40
inset_margin = 4
inset_border = 2
label_size = 12
"""


def _second_checkpoint(path: Path) -> None:
    """The default checkpoint with every weight tensor perturbed (a different model, same shape)."""
    import torch

    from b2f.inference.face_generator import DEFAULT_CHECKPOINT
    from b2f.model.checkpoint import load_checkpoint, save_checkpoint

    ck = load_checkpoint(DEFAULT_CHECKPOINT)
    g = torch.Generator().manual_seed(0)
    model = {k: v + 0.05 * v.std() * torch.randn(v.shape, generator=g)
             if v.is_floating_point() and v.numel() > 1 else v for k, v in ck["model"].items()}
    save_checkpoint(path, kind="b2f", model=model, model_config=ck["model_config"], extra=ck["extra"])


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    require(shutil.which("ffmpeg") is not None, "ffmpeg is not installed")
    require_default_models()
    from b2f.synth.world import generate_world

    root = tmp_path_factory.mktemp("systems")
    generate_world(root / "world", 5, seed=3, duration_s=1.5, progress=False)
    _second_checkpoint(root / "v2.pt")
    (root / "study.toml").write_text(study_toml(root / "world"))
    return root


@pytest.fixture(scope="module")
def built(study):
    return build_study(study / "study.toml", study / "pkg", workers=2, progress=False)


def test_the_manifest_records_designs_systems_and_every_pair(built):
    m = load_manifest(built.out_dir)
    tour, appr = m.experiments
    assert (tour.design, tour.systems, tour.derangement) == ("tournament", SYSTEMS, None)
    assert (appr.design, appr.systems) == ("appropriateness", ["b2f", "anchor"])
    assert sorted(appr.derangement.items()) == [("clip_00000", "clip_00001"), ("clip_00001", "clip_00000")]
    main = [s for s in m.stimuli if s.kind == "main"]
    # 2 clips x 6 system pairs + 2 clips x 2 systems, each pair in both side orders
    assert len(main) == 2 * (2 * 6 + 2 * 2)
    for s in main:
        method = s.side_a if s.method_side == "A" else s.side_b
        if s.experiment == "tournament":
            assert {s.side_a, s.side_b} <= set(SYSTEMS) and s.baseline != method
        else:
            assert s.baseline == f"misaligned:{method}"
    pairs = {s.pair for s in main if s.experiment == "tournament"}
    assert "tournament:clip_00000:b2f~static" in pairs and len(pairs) == 12
    from analysis.designs import read_designs

    designs = read_designs(built.out_dir)
    assert designs.systems == {"tournament": tuple(SYSTEMS), "appropriateness": ("b2f", "anchor")}
    assert len(designs.stimuli) == 24
    report = check_package(built.out_dir)
    assert report.ok, report.problems


def test_the_manifest_records_what_each_system_is_and_the_presentation_keys(built, study):
    # issue 39: a reported result names exactly what was compared (docs/manifest.md, systems)
    from b2f.arkit.converter import default_checkpoint_path
    from b2f.inference.face_generator import DEFAULT_CHECKPOINT

    m = load_manifest(built.out_dir)
    p = m.study.presentation
    assert (p.resume_hours, p.end_after_problems, p.end_after_failures) == (6.0, 3, 1)  # the TOML's keys
    raw = json.loads((built.out_dir / "manifest.json").read_text())["systems"]
    assert raw == m.systems and set(raw) == {*SYSTEMS, "misaligned:b2f", "misaligned:anchor"}

    def sha(path: Path) -> str:  # an independent sha256 of the file
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()

    conv = sha(default_checkpoint_path())
    none = {"checkpoint_sha256": None, "ridge_world_hash": None, "face_source": None, "of": None}
    assert raw["b2f"] == {**none, "kind": "checkpoint", "checkpoint_sha256": sha(DEFAULT_CHECKPOINT),
                          "converter_sha256": conv}
    assert raw["b2f_v2"] == {**none, "kind": "checkpoint", "checkpoint_sha256": sha(study / "v2.pt"),
                             "converter_sha256": conv}
    assert raw["b2f_v2"]["checkpoint_sha256"] != raw["b2f"]["checkpoint_sha256"]
    assert raw["static"] == {**none, "kind": "static", "converter_sha256": conv}
    world = raw["anchor"]["ridge_world_hash"]
    assert raw["anchor"]["kind"] == "ridge" and re.fullmatch(r"[0-9a-f]{64}", world)
    assert raw["anchor"]["checkpoint_sha256"] is None
    assert raw["misaligned:anchor"] == {**none, "kind": "misaligned", "ridge_world_hash": world,
                                        "converter_sha256": conv, "of": "anchor"}


def test_each_system_shows_its_own_face(built, study):
    from b2f.evaluation.ridge import fit_ridge
    from b2f.motion.features import face_features, model_body
    from b2f.motion.motionx import load_clip
    from b2f.training.dataset import load_clip_set

    sides = json.loads((built.out_dir / "faces" / "sides.json").read_text())["pairs"]

    def face(pair: str, role: str) -> np.ndarray:
        name = sides[pair][role]["face"]
        return None if name is None else np.load(built.out_dir / "faces" / name)

    pair = "tournament:clip_00000:b2f~b2f_v2"
    a, b = face(pair, "method"), face(pair, "baseline")
    assert np.abs(a["arkit"] - b["arkit"]).mean() > 1e-3  # two checkpoints, two faces
    assert face("tournament:clip_00000:anchor~static", "baseline") is None  # static: the neutral face
    # the ridge face is the anchor fit independently on the same world, from this clip's body
    clips = load_clip_set(study / "world", "features")
    anchor = fit_ridge(clips.bodies, clips.faces)
    w = study / "world" / "motion_data" / "smplx_322" / "synthetic"
    body = model_body(load_clip(w / "clip_00000.npy").slice(0, 30), "features")
    style = face_features(load_clip(w / "clip_00004.npy")).mean(0, keepdims=True)
    ridge = face("tournament:clip_00000:b2f~anchor", "baseline")
    got = np.concatenate([ridge["expression"], ridge["jaw"]], axis=1)
    assert np.allclose(got, anchor.predict(body, style), atol=1e-4)
    # appropriateness: the mismatched side is the same system's face of the partner's body
    mis = sides["appropriateness:clip_00000:anchor"]["baseline"]
    assert (mis["condition"], mis["face_clip"]) == ("misaligned:anchor", "clip_00001")


def test_a_rebuild_renders_nothing(built, study):
    again = build_study(study / "study.toml", study / "pkg", workers=1, progress=False)
    assert again.rendered == 0 and again.faces_generated == 0


def _answer(stim, rng: random.Random) -> str:
    """The planted participants: the stronger system (the matched face) strongly, 10 % slightly
    the other way."""
    method = stim.side_a if stim.method_side == "A" else stim.side_b
    if stim.experiment == "tournament":
        a_wins = PLANTED[stim.side_a] > PLANTED[stim.side_b]
    else:
        a_wins = stim.side_a == method
    if rng.random() < 0.1:
        return "slightly_b" if a_wins else "slightly_a"
    return "strongly_a" if a_wins else "strongly_b"


def test_served_exported_and_analysed(built, tmp_path, capsys):
    from study.server import create_app
    from study.server.export import export_responses

    db = f"sqlite:///{tmp_path / 'study.sqlite3'}"
    app = create_app(make_config(built.out_dir, db, tmp_path))
    m = load_manifest(built.out_dir)
    rng = random.Random(0)
    for i in range(60):  # 30 per experiment x 4 trials
        walker = Walker(app.test_client(), {"local": f"p{i:02d}"})  # a browser (cookies) each
        walker.enter()
        walker.to_trials()
        walker.refresh()
        plan = {t["position"]: t for t in plan_of(app, walker.token)}

        def response(pos: int, plan: dict = plan) -> str:
            t = plan[pos]
            if t["kind"] != "main":
                return f"strongly_{t['method_side'].lower()}"
            return _answer(m.stimulus(t["stimulus"]), rng)

        walker.answer_all(response)
        assert walker.post("complete").status_code == 200
    app.extensions["b2f_study_db.engine"].dispose()
    csv = tmp_path / "responses.csv"
    assert export_responses(db, csv) > 0
    served = pd.read_csv(csv)
    assert set(served["experiment"]) == {"tournament", "appropriateness"}
    assert set(served["stimulus"]) <= {s.id for s in m.stimuli}  # the server serves the pairs as built
    out = tmp_path / "report"
    capsys.readouterr()
    assert b2f(["analyze", str(csv), "--manifest", str(built.out_dir), "--out", str(out),
                "--bootstrap", "500"]) == 0
    printed = capsys.readouterr().out
    records = m.systems
    for name in SYSTEMS:  # beside the ranking: each system's kind and hashes (12 hex digits)
        rec = records[name]
        line = next(x for x in printed.splitlines() if x.startswith(f"  tournament / {name}: "))
        assert rec["kind"] in line
        for key in ("checkpoint_sha256", "converter_sha256", "ridge_world_hash"):
            assert (rec[key] or "-")[:12] in line
    prov = pd.read_csv(out / "systems.csv", keep_default_na=False)
    assert len(prov) == len(SYSTEMS) + 2  # the tournament's four, the appropriateness test's two
    got = prov.set_index(["experiment", "system"])
    assert got.loc[("tournament", "b2f_v2"), "checkpoint_sha256"] == records["b2f_v2"]["checkpoint_sha256"]
    assert got.loc[("appropriateness", "anchor"), "ridge_world_hash"] == records["anchor"]["ridge_world_hash"]
    assert "Systems compared" in (out / "report.md").read_text()
    bt = pd.read_csv(out / "bradley_terry.csv")
    for _, rows in bt.groupby("question"):
        assert list(rows.sort_values("rank")["system"]) == SYSTEMS  # the planted order
        assert (rows["ci_low"] <= rows["score"]).all() and (rows["score"] <= rows["ci_high"]).all()
    appr = pd.read_csv(out / "appropriateness.csv")
    assert set(appr["system"]) == {"b2f", "anchor"} and (appr["matched_share"] > 0.6).all()


def test_the_model_observer_predicts_a_ranking_and_separation_sizes(built):
    from toolkit.predict_systems import predict_systems

    pred = predict_systems(built.out_dir, participants=12, sims=2, n_boot=200, n_boot_search=100,
                           sizes=(8, 32))
    assert set(pred.ranking["experiment"]) == {"tournament"}
    for _, rows in pred.ranking.groupby("question"):
        assert sorted(rows["rank"]) == [1, 2, 3, 4] and set(rows["system"]) == set(SYSTEMS)
    assert len(pred.separation) == 3 * 3  # adjacent pairs x questions
    assert (pred.separation["diff"] >= 0).all()
    assert set(pred.appropriateness["system"]) == {"b2f", "anchor"}
    n = pred.separation["n_for_80_power"].dropna()
    assert n.isin([8, 32]).all()


def test_study_file_errors_name_file_table_and_key(study, tmp_path):
    def error(text: str) -> str:
        path = tmp_path / "bad.toml"
        path.write_text(text)
        with pytest.raises(ValueError) as exc:
            load_study_config(path)
        assert "\n" not in str(exc.value) and str(path) in str(exc.value)
        return str(exc.value)

    good = study_toml(study / "world")
    assert "[systems.anchor] kind: unknown kind 'lasso'" in error(good.replace('"ridge"', '"lasso"'))
    assert "[experiments[1]] systems: system 'static' is static" in error(
        study_toml(study / "world", appropriateness='["b2f", "static"]'))
    assert "unknown system 'nope'" in error(good.replace('"static"]', '"nope"]'))
    assert "[systems.mis] of: no system 'gone'" in error(
        study_toml(study / "world", extra='[systems.mis]\nkind = "misaligned"\nof = "gone"\n'))
    assert "[systems.b2f_v2] world: not a key" in error(good.replace('checkpoint = "v2.pt"', 'world = "x"'))


def test_truth_needs_clips_with_faces(study, tmp_path):
    from b2f.motion.motionx import load_clip, save_clip

    w = study / "world" / "motion_data" / "smplx_322" / "synthetic"
    clip = load_clip(w / "clip_00000.npy")
    clip.face_expr[:] = 0
    clip.pose_jaw[:] = 0
    save_clip(clip, tmp_path / "faceless.npy")
    text = study_toml(study / "world", extra='[systems.truth]\nkind = "truth"\n').replace(
        f'"{w}/clip_00000.npy"', f'"{tmp_path}/faceless.npy"').replace(
        'systems = ["b2f", "anchor"]', 'systems = ["truth", "b2f"]')
    (tmp_path / "v2.pt").symlink_to(study / "v2.pt")
    (tmp_path / "t.toml").write_text(text)
    with pytest.raises(ValueError, match=r"\[systems\.truth\] kind: clip 'faceless' .* has no face of its own"):
        validate_inputs(tmp_path / "t.toml", tmp_path / "pkg")
