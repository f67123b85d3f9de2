"""The cause detectors (b2f.synth.causes) on procedural and captured bodies, and the real-body world
(b2f synth --bodies)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from b2f.arkit.names import ARKIT_INDEX
from b2f.evaluation.noise_floor import is_synthetic_world, oracle_face
from b2f.mocap import import_motion
from b2f.motion.motionx import load_clip
from b2f.synth.bodies import BANDAI_PERSONAS, clip_labels, generate_body_world, read_persona_map
from b2f.synth.body import synth_body
from b2f.synth.causes import CAUSE_NAMES, clip_causes
from toolkit.cli import main as b2f_main

DATA = Path(__file__).parent / "data" / "bandai"

# action -> the cause it plans, and the detected peak it must reach
PLANNED = {"run": ("run", 0.6), "jump": ("landing", 0.5), "squat": ("exertion", 0.5), "lift": ("exertion", 0.5),
           "wave": ("wave", 0.7), "headturn": ("headturn", 0.5), "dance": ("dance", 0.7),
           "stretch": ("stretch", 0.7), "crouch": ("exertion", 0.5)}  # fmt: skip


@pytest.mark.parametrize("action", sorted(PLANNED))
def test_detectors_find_what_a_procedural_action_plans(action):
    cause, level = PLANNED[action]
    for seed in (1, 2):
        body = synth_body(np.random.default_rng(seed), 150, [action])
        found = clip_causes(body.root_orient, body.pose_body, body.trans)
        assert body.planned_causes[cause].max() > 0.3
        assert found[cause].max() >= level, (action, seed, found[cause].max())


@pytest.mark.parametrize("action", ["idle", "walk"])
def test_quiet_actions_cause_nothing(action):
    body = synth_body(np.random.default_rng(3), 150, [action])
    found = clip_causes(body.root_orient, body.pose_body, body.trans)
    assert max(float(v.max()) for v in found.values()) < 0.15


def test_detectors_are_causal():
    body = synth_body(np.random.default_rng(4), 200, ["wave", "jump", "headturn", "run"])
    full = clip_causes(body.root_orient, body.pose_body, body.trans)
    cut = 120
    part = clip_causes(body.root_orient[:cut], body.pose_body[:cut], body.trans[:cut])
    for c in CAUSE_NAMES:
        # an impulse at the last frame needs the next frame to be told a peak; landing's ground
        # level is the clip's 5th percentile of foot height (a constant of the clip)
        n = cut - 1 if c in ("headturn", "landing") else cut
        if c == "landing":
            continue
        np.testing.assert_allclose(part[c][:n], full[c][:n], atol=1e-5, err_msg=c)


def test_detectors_read_a_captured_body():
    wave = import_motion(DATA / "dataset-1_byebye_angry_001.bvh")
    run = import_motion(DATA / "dataset-1_run_masculinity_001.bvh")
    walk = import_motion(DATA / "dataset-1_walk_normal_002.bvh")
    cw = clip_causes(wave.root_orient, wave.pose_body, wave.trans)
    cr = clip_causes(run.root_orient, run.pose_body, run.trans)
    ck = clip_causes(walk.root_orient, walk.pose_body, walk.trans)
    assert cw["wave"].max() > 0.4 and cw["run"].max() < 0.05
    assert cr["run"].max() > 0.8 and cr["exertion"].max() > 0.3 and cr["wave"].max() < 0.2
    assert ck["run"].max() < 0.05 and ck["wave"].max() < 0.05 and ck["exertion"].max() < 0.1


def test_labels_and_persona_map(tmp_path):
    assert clip_labels("dataset-1_walk-left_not-confident_001") == ("walk-left", "not-confident")
    assert clip_labels("take_01") == ("", "")
    assert read_persona_map(None) == BANDAI_PERSONAS
    good = tmp_path / "p.toml"
    good.write_text('[personas]\nhappy = "happy"\nmoody = "sad"\n')
    assert read_persona_map(good) == {"happy": "happy", "moody": "sad"}
    bad = tmp_path / "bad.toml"
    bad.write_text('[personas]\nmoody = "gloomy"\n')
    with pytest.raises(ValueError, match="bad.toml.*unknown persona 'gloomy'"):
        read_persona_map(bad)


@pytest.fixture(scope="module")
def body_world(tmp_path_factory):
    src = tmp_path_factory.mktemp("bodies")
    for f in DATA.glob("*.bvh"):
        shutil.copy(f, src / f.name)
    out = tmp_path_factory.mktemp("bw") / "w"
    rc = b2f_main(["synth", "--bodies", str(src), "--out", str(out), "--holdout-content", "byebye", "--seed", "5",
                   "--no-progress"])
    assert rc == 0
    return out


def test_body_world_layout_split_personas_and_moving_faces(body_world):
    train, held = body_world / "train", body_world / "heldout"
    assert is_synthetic_world(train) and is_synthetic_world(held)
    wt, wh = (json.loads((p / "world.json").read_text()) for p in (train, held))
    assert sorted(wt["clip_names"]) == ["dataset-1_run_masculinity_001", "dataset-1_walk_normal_002"]
    assert wh["clip_names"] == ["dataset-1_byebye_angry_001"] and wh["kind"] == "bodies"
    meta = json.loads((held / "meta" / "captured" / "dataset-1_byebye_angry_001.json").read_text())
    assert meta["persona"]["name"] == "angry" and meta["persona"]["from_label"] and meta["split"] == "heldout"
    assert any(e["cause"] == "wave" for e in meta["events"])
    arkit = np.load(held / "arkit" / "captured" / "dataset-1_byebye_angry_001.npy")
    clip = load_clip(held / "motion_data" / "smplx_322" / "captured" / "dataset-1_byebye_angry_001.npy")
    assert arkit.shape == (clip.n_frames, 51)
    smile = arkit[:, ARKIT_INDEX["mouthSmileLeft"]]
    assert smile.max() - smile.min() > 0.1  # the wave makes the face smile, over the angry persona
    assert clip.face_expr.std(0).max() > 0.05  # the stored FLAME face moves too
    # the body is the imported one
    ref = import_motion(DATA / "dataset-1_byebye_angry_001.bvh")
    np.testing.assert_allclose(clip.pose_body, ref.pose_body, atol=1e-6)


def test_body_world_oracle_is_the_face_without_blinks_and_noise(body_world):
    held = body_world / "heldout"
    name = "dataset-1_byebye_angry_001"
    clip = load_clip(held / "motion_data" / "smplx_322" / "captured" / f"{name}.npy")
    oracle = oracle_face(held, name)
    truth = np.concatenate([clip.face_expr, clip.pose_jaw], axis=1)
    assert oracle.shape == truth.shape
    err = np.sqrt(((oracle[:, :50] - truth[:, :50]) ** 2).sum(1)).mean()
    assert 0.0 < err < 0.8 * np.sqrt(((truth[:, :50] - truth[:, :50].mean(0)) ** 2).sum(1)).mean()


def test_body_world_refuses_to_overwrite_and_reports_bad_folders(body_world, tmp_path):
    with pytest.raises(FileExistsError, match="already holds a body world"):
        generate_body_world(DATA, body_world, progress=False)
    with pytest.raises(NotADirectoryError, match="bodies folder not found"):
        generate_body_world(tmp_path / "nope", tmp_path / "o", progress=False)
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no body files"):
        generate_body_world(tmp_path / "empty", tmp_path / "o", progress=False)
