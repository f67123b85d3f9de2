"""Units of the stimulus audit and the model observer, without rendering (issue 14)."""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import pytest

from study.audit.coupling import coupling, null_distribution, percentile_in
from study.audit.flags import flag_row
from study.simulate.observer import (
    OBSERVER_THRESHOLDS,
    ObserverSettings,
    observer,
    observer_answer,
    observer_evidence,
)
from study.stimuli.config import AuditConfig


def _signals(rng: np.random.Generator, n: int = 120) -> dict[str, np.ndarray]:
    kernel = np.ones(9) / 9
    return {f"s{i}": np.convolve(rng.normal(size=n + 8), kernel, "valid") for i in range(3)}


def test_coupling_is_high_for_a_face_driven_by_its_body_and_zero_for_a_still_face() -> None:
    rng = np.random.default_rng(0)
    bodies = {f"c{i}": _signals(rng) for i in range(6)}
    # each face follows its own body 5 frames later, plus a little noise
    faces = {k: {f"f{j}": np.roll(v[f"s{j}"], 5) + 0.2 * rng.normal(size=120) for j in range(2)}
             for k, v in bodies.items()}
    aligned = [coupling(bodies[k], faces[k]) for k in bodies]
    null = null_distribution(bodies, faces)
    assert len(null) == 30  # every body with every other clip's face
    assert min(aligned) > np.percentile(null, 95)
    assert all(percentile_in(a, null) == 100 for a in aligned)
    still = {"f0": np.zeros(120), "f1": np.full(120, 0.3)}
    assert coupling(bodies["c0"], still) == 0.0


def test_coupling_counts_only_a_face_that_reacts_after_the_body_and_rises_with_it() -> None:
    rng = np.random.default_rng(1)
    body = _signals(rng, 150)
    s = body["s0"]
    causal = {"f": np.roll(s, 6)}       # the face follows the body 0.2 s later
    leading = {"f": np.roll(s, -6)}     # the face moves 0.2 s before the body
    inverted = {"f": -np.roll(s, 6)}    # the face falls when the body's signal rises
    c = coupling(body, causal)
    assert c > 0.95
    assert coupling(body, leading) < c - 0.4
    assert coupling(body, inverted) < c - 0.4


def test_flags_follow_the_thresholds() -> None:
    cfg = AuditConfig()
    row = {"baseline": "misaligned", "face_std_method": 0.03, "face_std_baseline": 0.03,
           "face_std_difference": 0.0, "coupling_difference": 0.01, "screen_difference": 0.0,
           "screen_energy_method": 1.0, "screen_energy_baseline": 0.01, "jerk_ratio": float("nan")}
    flags = flag_row(row, cfg)
    assert flags["indistinguishable"] and flags["screen_frozen"] and not flags["static_moves"]
    assert flags["flags"] == "indistinguishable;screen_frozen"
    row.update(coupling_difference=0.2, screen_energy_baseline=1.0)
    assert flag_row(row, cfg)["flags"] == ""
    static = {**row, "baseline": "static", "face_std_baseline": 0.01, "face_std_difference": 0.02,
              "face_distance": 0.05, "screen_difference": 0.5}
    assert flag_row(static, cfg)["flags"] == "static_moves"


def _static_row(method: np.ndarray, baseline: np.ndarray, screen: dict[str, float]) -> dict[str, object]:
    from study.audit.motion import face_distance, face_std

    row = {"baseline": "static", "face_std_method": face_std(method), "face_std_baseline": face_std(baseline),
           "face_distance": face_distance(method, baseline), "coupling_difference": 0.0,
           "jerk_ratio": float("nan"), **screen}
    row["face_std_difference"] = row["face_std_method"] - row["face_std_baseline"]
    return row


def test_held_smile_is_told_from_the_neutral_face_with_arms_crossing_the_inset() -> None:
    from b2f.arkit.names import ARKIT_NAMES

    cfg = AuditConfig()
    n, idx = 90, {name: ARKIT_NAMES.index(name) for name in ARKIT_NAMES}
    neutral = np.zeros((n, len(ARKIT_NAMES)))
    smile = neutral.copy()
    smile[:, [idx["mouthSmileLeft"], idx["mouthSmileRight"]]] = 0.6
    smile[:, [idx["cheekSquintLeft"], idx["cheekSquintRight"]]] = 0.3
    # hands crossing both insets: the same large pixel energy on both sides, no difference on
    # screen (what made the old pixel rule call the pair indistinguishable)
    arms = {"screen_energy_method": 2.5, "screen_energy_baseline": 2.5, "screen_difference": 0.0}
    held = _static_row(smile, neutral, arms)
    assert held["face_std_difference"] < cfg.min_face_std_difference  # neither face moves
    assert held["face_distance"] > 4 * cfg.min_face_distance
    assert not flag_row(held, cfg)["indistinguishable"]
    assert flag_row(_static_row(neutral, neutral, arms), cfg)["indistinguishable"]
    faint = neutral.copy()
    faint[:, idx["mouthSmileLeft"]] = 0.05  # one weight barely on: no visible difference
    assert flag_row(_static_row(faint, neutral, arms), cfg)["indistinguishable"]
    # a face that moves in the data but is frozen on screen still cannot show its contrast
    moving = smile + 0.2 * np.sin(np.linspace(0, 12, n))[:, None] * (smile > 0)
    frozen = _static_row(moving, neutral, {**arms, "screen_energy_method": 0.0})
    assert flag_row(frozen, cfg)["indistinguishable"] and flag_row(frozen, cfg)["screen_frozen"]


def test_audit_table_in_the_study_file(tmp_path: Path) -> None:
    from study.audit.settings import audit_config

    cfg = audit_config('[audit]\nmin_coupling_difference = 0.1\n', tmp_path / "manifest.json")
    assert cfg.min_coupling_difference == 0.1 and cfg.min_step_jerk_ratio == 3.0
    with pytest.raises(ValueError, match=r"\[audit\] min_screen_energy: must be >= 0"):
        audit_config("[audit]\nmin_screen_energy = -1\n", tmp_path / "manifest.json")
    with pytest.raises(ValueError, match=r"\[audit\].*unknown key 'nonsense'"):
        audit_config("[audit]\nnonsense = 1\n", tmp_path / "manifest.json")


def test_observer_is_an_ordinal_logistic_function_of_the_evidence() -> None:
    cfg = ObserverSettings()
    same = {"face_std_method": 0.03, "face_std_baseline": 0.03, "coupling_difference": 0.0}
    assert observer_evidence(same, "naturalness", cfg) == 0.0
    better = {**same, "coupling_difference": 0.2}
    # by hand: visibility 0.03 / 0.04 = 0.75; 1.5 * 0.75 * 0.2 / 0.1 = 2.25
    assert observer_evidence(better, "naturalness", cfg) == pytest.approx(2.25)
    rng = random.Random(1)
    scale = ["strongly_a", "slightly_a", "no_difference", "slightly_b", "strongly_b"]
    answers = [observer_answer(0.0, "A", 0.0, 0.0, 1.0, scale, rng) for _ in range(20000)]
    # P(no_difference) = F(0.8) - F(-0.8) for the standard logistic F
    f = lambda x: 1 / (1 + np.exp(-x))  # noqa: E731
    assert answers.count("no_difference") / 20000 == pytest.approx(f(0.8) - f(-0.8), abs=0.015)
    assert OBSERVER_THRESHOLDS == (-2.5, -0.8, 0.8, 2.5)
    audit = {"p": {**better, "baseline": "misaligned"}}
    stimuli = {"a.mp4": {"pair": "p", "kind": "main", "method_side": "A"},
               "b.mp4": {"pair": "p", "kind": "main", "method_side": "B"}}
    policy = observer(audit, stimuli, seed=3)
    got = [policy({"video": f"/v/{v}?x=1"}, "naturalness", scale, rng) for v in ("a.mp4", "b.mp4") * 500]
    on_a, on_b = got[0::2], got[1::2]
    assert sum(r.endswith("_a") for r in on_a) > 350 and sum(r.endswith("_b") for r in on_b) > 350
