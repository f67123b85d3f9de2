"""The linear anchor of every evaluation (b2f.evaluation.ridge) and the evaluation's anchor row."""

from __future__ import annotations

import numpy as np
import pytest

from b2f.evaluation.evaluate import anchor_fit_clips, evaluate, ridge_generator
from b2f.evaluation.metrics import amplitude_ratio, l2_error, motion_error, offset_error
from b2f.evaluation.ridge import fit_ridge, window_features


def test_window_features_repeat_edges():
    body = np.arange(5, dtype=float)[:, None]  # (5, 1)
    w = window_features(body, half=2, stride=1)
    assert w.shape == (5, 5)
    np.testing.assert_array_equal(w[0], [0, 0, 0, 1, 2])
    np.testing.assert_array_equal(w[4], [2, 3, 4, 4, 4])


def test_fit_is_the_ridge_solution():
    rng = np.random.default_rng(0)
    bodies = [rng.normal(size=(40, 6)) for _ in range(3)]
    faces = [rng.normal(size=(40, 53)) for _ in range(3)]
    a = fit_ridge(bodies, faces, lam=3.0, half=2, stride=1)
    x = np.concatenate([a.design(b, f) for b, f in zip(bodies, faces, strict=True)])
    y = np.concatenate(faces)
    xc, yc = x - x.mean(0), y - y.mean(0)
    # the same minimiser from an augmented least-squares system (independent route)
    aug_x = np.vstack([xc, np.sqrt(3.0) * np.eye(xc.shape[1])])
    aug_y = np.vstack([yc, np.zeros((xc.shape[1], 53))])
    ref = np.linalg.lstsq(aug_x, aug_y, rcond=None)[0]
    np.testing.assert_allclose(a.coef, ref, atol=1e-8)


def test_ridge_recovers_a_lagged_linear_face():
    rng = np.random.default_rng(1)
    bodies = [rng.normal(size=(200, 4)) for _ in range(6)]
    faces = []
    for b in bodies:
        f = np.zeros((200, 53))
        f[3:, 0] = 0.5 * b[:-3, 1]  # the face follows body channel 1 three frames later
        f[:, 5] = 0.2 * b[:, 0]
        faces.append(f)
    a = fit_ridge(bodies, faces, lam=0.1, half=6, stride=3)
    pred = a.predict(bodies[0], faces[0])
    assert np.abs(pred[10:190, 5] - faces[0][10:190, 5]).max() < 0.02
    assert np.corrcoef(pred[10:190, 0], faces[0][10:190, 0])[0, 1] > 0.9


def test_amplitude_ratio():
    rng = np.random.default_rng(2)
    gt = rng.normal(size=(50, 53))
    assert amplitude_ratio(gt, gt) == pytest.approx(1.0)
    assert amplitude_ratio(0.5 * gt + 3.0, gt) == pytest.approx(0.5)
    assert amplitude_ratio(np.repeat(gt.mean(0, keepdims=True), 50, 0), gt) == pytest.approx(0.0, abs=1e-9)


@pytest.fixture(scope="module")
def small_world(tmp_path_factory):
    from b2f.synth import generate_world

    root = tmp_path_factory.mktemp("anchor")
    generate_world(root / "fit", n_clips=40, seed=5, progress=False)
    generate_world(root / "test", n_clips=8, seed=6, progress=False)
    return root


def test_offset_and_motion_split_the_error():
    t = np.linspace(0, 6, 60)[:, None]
    gt = np.concatenate([np.sin(t), np.cos(2 * t)], axis=1) + np.array([0.5, -0.2])
    shifted = gt + np.array([0.3, -0.4])  # right motion, wrong resting face
    assert offset_error(shifted, gt) == pytest.approx(np.sqrt((0.3**2 + 0.4**2) / 2))
    assert motion_error(shifted, gt) == pytest.approx(0.0, abs=1e-12)
    still = np.repeat(gt.mean(0, keepdims=True), len(gt), 0)  # right resting face, no motion
    assert offset_error(still, gt) == pytest.approx(0.0, abs=1e-12)
    assert motion_error(still, gt) == pytest.approx(l2_error(gt - gt.mean(0), np.zeros_like(gt)))
    assert motion_error(0.5 * gt, gt) == pytest.approx(0.5 * motion_error(still, gt))


def test_anchor_beats_static_and_deranged(small_world):
    from b2f.evaluation.evaluate import evaluate_checkpoint
    from b2f.training.dataset import load_clip_set

    fit = load_clip_set(small_world / "fit")
    test = load_clip_set(small_world / "test")
    row = evaluate_checkpoint(ridge_generator(fit), test, None, seed=0, name="ridge")
    assert row.l2_aligned < 0.6 * row.l2_static, row
    assert row.l2_aligned < 0.75 * row.l2_deranged, row
    assert 0.3 < row.amplitude < 1.3, row


def test_evaluate_adds_the_anchor_row(small_world):
    rows = evaluate([None], small_world / "test", split="all", fit_data=small_world / "fit")
    assert [r.variant for r in rows] == ["fixed", "ridge", "oracle"]
    assert rows[0].clips == rows[1].clips == rows[2].clips == 8
    # the noise floor lies below the anchor, and the oracle moves less than the truth (no blinks)
    assert 0 < rows[2].l2_aligned < rows[1].l2_aligned
    assert 0.5 < rows[2].amplitude < 1.0
    # the oracle row also has its deranged l2 (another clip's body reactions, the clip's own
    # persona) and its face std; the columns not defined for it stay NaN
    from b2f.training.dataset import load_clip_set

    floor = rows[2]
    assert 0 < floor.l2_aligned < 0.5 * floor.l2_deranged
    truth_std = np.mean([f[:, :50].std(0).mean() for f in load_clip_set(small_world / "test").faces])
    assert 0.5 * truth_std < floor.face_std < truth_std  # the oracle moves less than the truth (no blinks)
    assert np.isnan(floor.l2_static) and np.isnan(floor.std_aligned) and np.isnan(floor.ood_share)
    assert rows[1].checkpoint.startswith("ridge")
    assert rows[0].l2_static == pytest.approx(rows[1].l2_static, rel=0.2)
    # the offset/motion split: every row is scored against the same still face's motion, the
    # oracle's motion error lies below the anchor's, and the anchor moves better than a still face
    assert rows[0].l2_motion_still == rows[1].l2_motion_still == pytest.approx(floor.l2_motion_still)
    assert 0 < floor.l2_motion < rows[1].l2_motion < rows[1].l2_motion_still
    assert all(0 <= r.l2_offset < r.l2_aligned for r in rows)


def test_oracle_face_is_the_clip_without_blinks_and_noise(small_world):
    from b2f.evaluation.noise_floor import oracle_face
    from b2f.training.dataset import load_clip_set

    clips = load_clip_set(small_world / "test")
    o = oracle_face(small_world / "test", clips.names[0])
    assert o.shape == clips.faces[0].shape
    gap = np.abs(o - clips.faces[0])
    assert 0 < gap.mean() < 0.05  # the same clip, less the unpredictable parts


def test_anchor_needs_training_data_or_fit_data(tmp_path):
    with pytest.raises(ValueError, match="--fit-data"):
        anchor_fit_clips({"data": str(tmp_path / "gone"), "train_clips": ["a"]}, None)
