"""The synthetic world: layout, reader round trip, determinism, and the structure B2F must learn."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from b2f.arkit.names import ARKIT_INDEX
from b2f.motion.features import body_features, clip_features
from b2f.motion.motionx import load_clip, load_directory
from b2f.motion.rotations import rot6d_to_matrix
from b2f.synth import generate_world, synth_clip
from b2f.synth.actions import ACTIONS
from b2f.synth.face_rules import PERSONA_NAMES
from toolkit.cli import main as b2f_main


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    out = tmp_path_factory.mktemp("world")
    assert (
        b2f_main(
            [
                "synth",
                "--out",
                str(out),
                "--clips",
                "5",
                "--seed",
                "11",
                "--duration",
                "4",
                "--no-progress",
            ]
        )
        == 0
    )
    return out


def test_world_layout_and_reader_round_trip(world):
    w = json.loads((world / "world.json").read_text())
    assert w["seed"] == 11 and w["clips"] == 5 and w["arkit_to_flame"]["shape"] == [51, 103]
    res = load_directory(world / "motion_data" / "smplx_322")
    assert len(res.clips) == 5 and res.errors == []
    for clip in res.clips:
        body, face = clip_features(clip)
        assert body.shape == (120, 144) and face.shape == (120, 53)
        assert np.isfinite(body).all() and np.isfinite(face).all()
        arkit = np.load(world / "arkit" / "synthetic" / f"{clip.name}.npy")
        assert arkit.shape == (120, 51) and arkit.min() >= 0.0 and arkit.max() <= 1.0
        meta = json.loads((world / "meta" / "synthetic" / f"{clip.name}.json").read_text())
        label = (
            (world / "texts" / "emotion" / "synthetic" / f"{clip.name}.txt")
            .read_text()
            .splitlines()[0]
        )
        assert meta["persona"]["label"] == label and meta["persona"]["name"] in PERSONA_NAMES
        assert {a["name"] for a in meta["actions"]} <= set(ACTIONS)
        # faces are the ARKit ground truth through the saved linear map (expr 0..49, jaw)
        m = np.load(world / "arkit_to_flame.npy")
        np.testing.assert_allclose(clip.face_expr, arkit @ m[:, :50], atol=1e-5)
        np.testing.assert_allclose(clip.pose_jaw, arkit @ m[:, 100:], atol=1e-6)
        # feet on the ground, pelvis at a standing-to-crouching height (OFFICIAL_B2F.md §6.3 filter)
        assert (clip.trans[:, 1] > 0).all() and (clip.trans[:, 1] <= 1.7 + 0.4).all()


def test_world_is_deterministic_for_a_seed(world, tmp_path):
    generate_world(tmp_path / "again", 5, 11, duration_s=4.0, progress=False)
    generate_world(tmp_path / "other", 2, 12, duration_s=4.0, progress=False)
    for name in ("clip_00000", "clip_00004"):
        rel = f"motion_data/smplx_322/synthetic/{name}.npy"
        assert (world / rel).read_bytes() == (tmp_path / "again" / rel).read_bytes()
        assert (world / f"arkit/synthetic/{name}.npy").read_bytes() == (
            tmp_path / "again" / f"arkit/synthetic/{name}.npy"
        ).read_bytes()
    rel = "motion_data/smplx_322/synthetic/clip_00000.npy"
    assert not np.array_equal(
        load_clip(world / rel).to_array(), load_clip(tmp_path / "other" / rel).to_array()
    )
    with pytest.raises(FileExistsError, match="world.json"):
        generate_world(tmp_path / "again", 1, 11, progress=False)


def _smooth(x: np.ndarray, k: int = 5) -> np.ndarray:
    return np.convolve(x, np.ones(k) / k, "same")


def _body_cues(body: np.ndarray) -> dict[str, np.ndarray]:
    """Cues computed from the 144-dim feature only (joint order of FEATURE_JOINTS)."""
    f = body.reshape(-1, 12, 12)  # (T, joint, [pos 3, rot6d 6, vel 3])
    head = rot6d_to_matrix(torch.as_tensor(f[:, 5, 3:9])).numpy()
    head_yaw = np.unwrap(np.arctan2(head[:, 0, 2], head[:, 2, 2]))
    return {
        "pelvis_rising": _smooth(np.maximum(f[:, 0, 10], 0.0)),
        "feet_falling": _smooth(np.maximum(-np.minimum(f[:, 1, 10], f[:, 2, 10]), 0.0)),
        "head_yaw_speed": _smooth(np.abs(np.gradient(head_yaw)) * 30.0),
        "hand_above_head": np.maximum(f[:, 8, 1], f[:, 9, 1]) - f[:, 5, 1],
    }


@pytest.fixture(scope="module")
def neutral_clips():
    """30 random-action clips of 8 s with the neutral persona, and their body cues."""
    clips = [synth_clip(s, 8.0, persona="neutral") for s in range(30)]
    return clips, [_body_cues(body_features(c.clip)) for c in clips]


# cue -> (face channel, lag in frames); rules in docs/synthetic_world.md
CAUSE_CHECKS = {
    "pelvis_rising": ("browDownLeft", 10),  # exertion (squat/lift/crouch rise, take-off) -> strain
    "feet_falling": ("jawOpen", 10),  # landing -> mouth open
    "head_yaw_speed": ("eyeWideLeft", 10),  # rapid head turn (impulse at its fastest frame) -> surprise
    "hand_above_head": ("mouthSmileLeft", 10),  # waving -> smile
}


@pytest.mark.parametrize("cue", sorted(CAUSE_CHECKS))
def test_body_driven_face_channels_correlate_with_their_causes(neutral_clips, cue):
    channel, lag = CAUSE_CHECKS[cue]
    clips, all_cues = neutral_clips
    cues = [c[cue] for c in all_cues]
    face = np.concatenate([c.arkit[:, ARKIT_INDEX[channel]] for c in clips])

    def lagged(q):
        return np.concatenate([np.zeros(lag), q[:-lag]])

    aligned = np.corrcoef(np.concatenate([lagged(q) for q in cues]), face)[0, 1]
    deranged = np.corrcoef(
        np.concatenate([lagged(cues[(i + 1) % len(cues)]) for i in range(len(cues))]), face
    )[0, 1]
    # measured (seeds 0..29): see the numbers in docs/synthetic_world.md
    assert aligned > 0.4, (cue, aligned)
    assert deranged < 0.2, (cue, deranged)


def test_persona_changes_face_statistics_not_the_body():
    happy = synth_clip(7, 6.0, persona="happy")
    sad = synth_clip(7, 6.0, persona="sad")
    for field in ("root_orient", "pose_body", "trans"):
        np.testing.assert_array_equal(getattr(happy.clip, field), getattr(sad.clip, field))
    ix = ARKIT_INDEX
    smile = [ix["mouthSmileLeft"], ix["mouthSmileRight"]]
    frown = [ix["mouthFrownLeft"], ix["mouthFrownRight"]]
    assert happy.arkit[:, smile].mean() > sad.arkit[:, smile].mean() + 0.25
    assert sad.arkit[:, frown].mean() > happy.arkit[:, frown].mean() + 0.25
    # in FLAME terms too: the expression means differ clearly
    assert np.abs(happy.clip.face_expr.mean(0) - sad.clip.face_expr.mean(0)).max() > 0.5


def test_persona_is_independent_of_the_action():
    # random personas over 48 clips: the smile mean separates happy clips from the rest
    clips = [synth_clip(100 + s, 2.0) for s in range(48)]
    names = [c.meta["persona"]["name"] for c in clips]
    assert len(set(names)) >= 6
    smile = np.array([c.arkit[:, ARKIT_INDEX["mouthSmileLeft"]].mean() for c in clips])
    is_happy = np.array([n == "happy" for n in names])
    assert smile[is_happy].mean() > smile[~is_happy].mean() + 0.2
    # the action plan of a seed does not depend on the persona drawn with it
    a = synth_clip(5, 3.0, persona="angry").meta["actions"]
    b = synth_clip(5, 3.0, persona="fearful").meta["actions"]
    assert a == b


def test_fixed_action_sequence_and_bad_names():
    sc = synth_clip(0, 6.0, actions=["idle", "jump", "wave"])
    assert [a["name"] for a in sc.meta["actions"]] == ["idle", "jump", "wave"]
    assert any(e["cause"] == "landing" for e in sc.meta["events"])
    with pytest.raises(ValueError, match="unknown"):
        synth_clip(0, 2.0, actions=["moonwalk"])
    with pytest.raises(ValueError, match="persona"):
        synth_clip(0, 2.0, persona="bored")
