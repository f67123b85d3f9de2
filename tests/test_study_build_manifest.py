"""The manifest (study.manifest.model): round trip, validation naming the field, lightweight import."""

from __future__ import annotations

import copy
import json
import subprocess
import sys

import pytest

from contracts.responses import SCALE_VALUES
from study.manifest.reader import load_manifest, manifest_from_dict
from study.manifest.writer import write_manifest


def _stim(sha, pair, exp, kind, clip, a, b, side, baseline):
    return {"id": sha[:20], "pair": pair, "experiment": exp, "kind": kind, "clip": clip,
            "side_a": a, "side_b": b, "method_side": side, "baseline": baseline,
            "file": f"videos/{sha}.mp4", "poster": f"posters/{sha}.png", "duration_s": 2.0,
            "frames": 60, "fps": 30, "width": 256, "height": 128, "bytes": 1000, "sha256": sha}


def sample() -> dict:
    h = [c * 64 for c in "0123456789abcdef"]
    return {
        "format": 1,
        "study": {
            "id": "s", "title": "T",
            "questions": [{"id": "naturalness", "text": "Which is more natural?"}],
            "scale": [{"value": v, "label": v.replace("_", " ")} for v in SCALE_VALUES],
            "presentation": {"main_trials": 2, "catch_trials": 1, "seed": 5},
            "platforms": {"prolific": {"completion_code": "X"}},
        },
        "experiments": [
            {"name": "misaligned", "preset": "misaligned", "method": "aligned", "baseline": "misaligned",
             "clips": ["c1", "c2"], "derangement": {"c1": "c2", "c2": "c1"}},
        ],
        "stimuli": [
            _stim(h[0], "misaligned:c1", "misaligned", "main", "c1", "aligned", "misaligned", "A", "misaligned"),
            _stim(h[1], "misaligned:c1", "misaligned", "main", "c1", "misaligned", "aligned", "B", "misaligned"),
            _stim(h[2], "misaligned:c2", "misaligned", "main", "c2", "aligned", "misaligned", "A", "misaligned"),
            _stim(h[3], "misaligned:c2", "misaligned", "main", "c2", "misaligned", "aligned", "B", "misaligned"),
            _stim(h[4], "catch:c3", None, "catch", "c3", "aligned", "step", "A", "step"),
            _stim(h[5], "catch:c3", None, "catch", "c3", "step", "aligned", "B", "step"),
        ],
        "practice": {"id": "p", "file": f"videos/{h[6]}.mp4", "poster": None, "duration_s": 2.0,
                     "frames": 60, "width": 256, "height": 128, "sha256": h[6]},
        "seeds": {"build": 0, "derangement": 7, "presentation": 5},
        "versions": {"toolkit": "0.1.0"},
        "study_file": "[study]\nid = 's'\n",
    }


def test_round_trip_and_lookups(tmp_path):
    m = manifest_from_dict(sample())
    path = write_manifest(m, tmp_path)
    assert path == tmp_path / "manifest.json"
    assert load_manifest(tmp_path) == m
    assert load_manifest(path) == m
    assert not list(tmp_path.glob(".*tmp"))  # the temporary file was renamed away
    pairs = m.pairs("misaligned")
    assert set(pairs) == {"misaligned:c1", "misaligned:c2"}
    assert pairs["misaligned:c1"]["B"].side_a == "misaligned"
    assert [s.pair for s in m.stimuli_for("misaligned", "catch")] == ["catch:c3", "catch:c3"]
    assert m.experiment("misaligned").derangement == {"c1": "c2", "c2": "c1"}
    # optional keys are left out when unset, so format-1 readers see the documented shape
    written = json.loads(path.read_text())
    assert "expected" not in written["stimuli"][0] and "contact_sheet" not in written


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d.update(format=2), "format: unsupported manifest format 2"),
        (lambda d: d["stimuli"][1].update(method_side="C"), "stimuli[1].method_side: expected 'A' or 'B'"),
        (lambda d: d["stimuli"].pop(1), "pair 'misaligned:c1'"),
        (lambda d: d["stimuli"][0].update(sha256="xyz"), "stimuli[0].sha256"),
        (lambda d: d["stimuli"][0].update(file="../etc/passwd"), "stimuli[0].file: must be a relative path"),
        (lambda d: d["stimuli"][0].update(frames="60"), "stimuli[0].frames: expected int"),
        (lambda d: d["stimuli"][0].update(experiment="other"), "unknown experiment 'other'"),
        (lambda d: d["stimuli"][0].update(baseline="static"), "stimuli[0].baseline"),
        (lambda d: d["experiments"][0].update(derangement={"c1": "c1", "c2": "c2"}), "paired with itself"),
        (lambda d: d["study"]["scale"].reverse(), "study.scale: values must be"),
        (lambda d: d["study"].pop("questions"), "study.questions: missing"),
        (lambda d: d["study"]["presentation"].update(main_trials=3), "has 2 main pairs but a participant sees 3"),
        (lambda d: d["stimuli"][4].update(kind="bonus"), "stimuli[4].kind"),
    ],
)
def test_invalid_manifests_name_the_field(edit, message):
    d = copy.deepcopy(sample())
    edit(d)
    with pytest.raises(ValueError) as err:
        manifest_from_dict(d, source="pkg/manifest.json")
    assert message in str(err.value) and "pkg/manifest.json" in str(err.value)


def _with_clips(d: dict) -> dict:
    d["clips"] = {
        "c1": {"source": "mocap/c1.bvh", "sha256": "a" * 64, "format": "bvh",
               "import": {"skeleton": "auto", "units": "auto", "up": "auto", "importer_version": 1}},
        "c2": {"source": "/data/c2.npz", "sha256": "b" * 64, "format": "amass",
               "import": {"skeleton": "auto", "units": "auto", "up": "auto", "importer_version": 1}},
        "c3": {"source": "clips/c3.npy", "sha256": "c" * 64, "format": "motionx"},
    }
    return d


def test_clip_sources_round_trip(tmp_path):
    """``clips`` (issue 15): each clip's source file, its hash, format and import options."""
    m = manifest_from_dict(_with_clips(sample()))
    assert m.clips["c1"].format == "bvh" and m.clips["c1"].import_options["importer_version"] == 1
    assert m.clips["c3"].import_options is None
    write_manifest(m, tmp_path)
    assert load_manifest(tmp_path) == m
    written = json.loads((tmp_path / "manifest.json").read_text())
    assert written["clips"] == _with_clips(sample())["clips"]  # the documented shape, exactly
    assert "clips" not in manifest_from_dict(sample()).to_dict()  # optional: absent when unset


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda c: c["c1"].update(sha256="nothex"), "clips.c1.sha256: expected 64 lowercase hex"),
        (lambda c: c["c2"].update(format="fbx"), "clips.c2.format: expected one of"),
        (lambda c: c["c3"].pop("source"), "clips.c3.source: missing"),
        (lambda c: c.pop("c3"), "clips: no record of clip 'c3'"),
        (lambda c: c["c1"].update({"import": "auto"}), "clips.c1.import: expected dict"),
    ],
)
def test_invalid_clip_sources_name_the_field(edit, message):
    d = _with_clips(sample())
    edit(d["clips"])
    with pytest.raises(ValueError) as err:
        manifest_from_dict(d, source="pkg/manifest.json")
    assert message in str(err.value)


def test_load_errors_name_the_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="no study manifest"):
        load_manifest(tmp_path)
    (tmp_path / "manifest.json").write_text("{not json")
    with pytest.raises(ValueError, match="manifest.json: not valid JSON"):
        load_manifest(tmp_path)


def test_instructed_stimuli_need_a_valid_expected_answer():
    d = copy.deepcopy(sample())
    h = "e" * 64, "f" * 64
    d["stimuli"] += [
        _stim(h[0], "instructed:c4", None, "instructed", "c4", "aligned", "static", "A", "static"),
        _stim(h[1], "instructed:c4", None, "instructed", "c4", "static", "aligned", "B", "static"),
    ]
    with pytest.raises(ValueError, match=r"stimuli\[6\].expected: missing"):
        manifest_from_dict(copy.deepcopy(d))
    for s in d["stimuli"][6:]:
        s["expected"] = {"naturalness": "strongly_a"}
        s["instruction"] = "Please answer Strongly A."
    m = manifest_from_dict(copy.deepcopy(d))
    assert m.stimuli[6].expected == {"naturalness": "strongly_a"}
    d["stimuli"][6]["expected"] = {"naturalness": "very_a"}
    with pytest.raises(ValueError, match="is not a scale value"):
        manifest_from_dict(d)


def test_import_is_light():
    # the HIT server imports this module: it must not pull in torch, pyrender or flask
    code = ("import sys, study.manifest.model; heavy = [m for m in ('torch', 'pyrender', 'flask', 'numpy') "
            "if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
