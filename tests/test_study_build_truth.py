"""Issue 35, point 3: a ``truth`` system on windows of the shipped BEAT2 recording builds, each truth
side's saved face is the captured window unchanged, its close-up moves on screen; with the
capture's ``[model] arkit_map`` the truth ARKit weights are the map's exact inverse."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO_ROOT, require
from study_build_support import require_default_models

from b2f.mocap.beat2 import write_windows
from b2f.model.embedded import resolve_b2f_checkpoint
from contracts.files import sha256_file
from study.manifest.reader import load_manifest
from study.stimuli.builder import build_study
from study.stimuli.faces import Faces
from study.stimuli.inputs import validate_inputs
from study.stimuli.system_provenance import system_records

RECORDING = REPO_ROOT / "b2f" / "data" / "captured" / "2_scott_0_1_1.npz"


def study_toml(motion: Path, ids: list[str], extra_model: str = "") -> str:
    paths = ", ".join(f'"{motion / i}.npz"' for i in ids)
    return f"""
[study]
id = "truth"
title = "Captured faces"
seed = 1

[model]
checkpoint = "default"
{extra_model}

[clips]
paths = [{paths}]
main = 2
duration_s = 1.0
offset_s = 0.2

[style]
clip = "{motion / ids[-1]}.npz"

[systems.truth]
kind = "truth"
[systems.static]
kind = "static"

[[experiments]]
design = "tournament"
systems = ["truth", "static"]

[catch]
clips = 1

[presentation]
main_trials = 2
catch_trials = 1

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


def _decode(video: Path, height: int, width: int) -> np.ndarray:
    raw = subprocess.run([shutil.which("ffmpeg"), "-v", "error", "-i", str(video), "-f", "rawvideo", "-pix_fmt",
                          "rgb24", "-"], check=True, capture_output=True).stdout
    return np.frombuffer(raw, np.uint8).reshape(-1, height, width, 3)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    require(shutil.which("ffmpeg") is not None, "ffmpeg is not installed")
    require_default_models()
    root = tmp_path_factory.mktemp("truth")
    ids = write_windows(RECORDING, root / "beat2", seconds=2.0)
    speech = [ids[20], ids[21], ids[3]]  # two main clips, one catch clip
    (root / "study.toml").write_text(study_toml(root / "beat2" / "smplxflame_30", speech))
    return root, build_study(root / "study.toml", root / "pkg", workers=1, progress=False)


def test_each_truth_side_is_the_captured_window_unchanged_and_it_moves_on_screen(built):
    root, result = built
    pkg = result.out_dir
    sides = json.loads((pkg / "faces" / "sides.json").read_text())["pairs"]
    m = load_manifest(pkg)
    main = [s for s in m.stimuli if s.kind == "main"]
    assert len(main) == 2 * 2  # 2 clips x 1 pair x both side orders
    assert m.systems["truth"]["face_source"].startswith("clip; ARKit = the converter")  # no map: a stand-in
    for s in main:
        role = "method" if s.side_a == "truth" and s.method_side == "A" or s.side_b == "truth" and s.method_side == "B" \
            else "baseline"
        saved = np.load(pkg / "faces" / sides[s.pair][role]["face"])
        window = np.load(root / "beat2" / "smplxflame_30" / f"{s.clip}.npz")
        cut = slice(6, 6 + 30)  # offset_s 0.2, duration_s 1.0 at 30 fps
        np.testing.assert_array_equal(saved["captured_expressions"], window["expressions"][cut].astype(np.float32))
        np.testing.assert_array_equal(saved["expression"], window["expressions"][cut, :50].astype(np.float32))
        np.testing.assert_array_equal(saved["jaw"], window["poses"][cut, 66:69])
        assert str(saved["arkit_method"]) == "converter" and "outside" in str(saved["arkit_note"])
        assert saved["arkit"].min() >= 0.0 and saved["arkit"].max() <= 1.0
        # the body is the same on both sides: what changes over time between the two halves is the face
        frames = _decode(pkg / s.file, s.height, s.width).astype(np.float32)  # (T, H, 2W, 3)
        w = frames.shape[2] // 2
        diff = frames[:, :, :w] - frames[:, :, frames.shape[2] - w:]
        assert diff.std(axis=0).mean() > 0.2, s.file  # the truth side's face moves against the still one


def test_with_the_captures_map_the_truth_weights_are_its_exact_inverse(tmp_path):
    require_default_models()
    rng = np.random.default_rng(0)
    arkit_map = rng.uniform(0.0, 0.5, (51, 103)).astype(np.float32)
    np.save(tmp_path / "mat_final.npy", arkit_map)
    motion = tmp_path / "beat2" / "smplxflame_30"
    motion.mkdir(parents=True)
    weights = {}
    for k in range(3):
        w = rng.uniform(0.0, 1.0, (45, 51)).astype(np.float32)
        flame = w @ arkit_map
        poses = np.zeros((45, 165), np.float32)
        poses[:, 66:69] = flame[:, 100:]
        name = f"7_sophie_0_{k}_{k}"
        np.savez(motion / f"{name}.npz", poses=poses, expressions=flame[:, :100], trans=np.zeros((45, 3)),
                 betas=np.zeros(300), mocap_frame_rate=np.int32(30), gender="neutral")
        weights[name] = w
    text = study_toml(motion, list(weights), extra_model=f'arkit_map = "{tmp_path / "mat_final.npy"}"')
    text = text.replace('checkpoint = "default"', 'checkpoint = "captured"')  # a shipped checkpoint by name
    (tmp_path / "study.toml").write_text(text)
    inputs = validate_inputs(tmp_path / "study.toml", tmp_path / "pkg")
    assert inputs.checkpoint_sha == sha256_file(resolve_b2f_checkpoint("captured"))
    truth = system_records(inputs.config, inputs.systems, inputs.converter_sha, inputs.arkit_map_sha)["truth"]
    assert truth["face_source"].endswith(sha256_file(tmp_path / "mat_final.npy"))
    assert truth["converter_sha256"] is None  # the map, not the converter, made its weights
    faces = Faces(inputs, tmp_path / "pkg")
    for clip_id in ("7_sophie_0_0_0", "7_sophie_0_1_1"):
        _, arkit, _ = faces.arkit(clip_id, "study", "truth")
        np.testing.assert_allclose(arkit, weights[clip_id][6:36], atol=1e-4)
    (tmp_path / "study.toml").write_text(text.replace("mat_final.npy", "missing.npy"))
    with pytest.raises(FileNotFoundError, match=r"study.toml: \[model\] arkit_map: .*missing.npy"):
        validate_inputs(tmp_path / "study.toml", tmp_path / "pkg2")
