"""Issue 39, point 6: the power search of ``b2f study predict`` simulates the observers once, at
the largest N, and subsamples (``toolkit.predict_power.SubsampledPower``); it must give the
answers of the search it replaced, which simulated and analysed every N afresh
(``toolkit.predict_power.simulated_power``).

The package is a manifest and a stimulus audit written here (no videos: the model observer
answers from the audit alone), with planted differences between the systems' faces so the
separation shares span 0..1 over the sizes tried. Timing is bench/predict_power.py's job.
"""

from __future__ import annotations

import csv
import gc
import json
from itertools import combinations
from pathlib import Path

import numpy as np
import pytest
from statsmodels.stats.multitest import multipletests

from study.simulate.observer import ObserverSettings
from toolkit.predict_power import (
    SubsampledPower,
    holm,
    search_resamples,
    simulated_power,
    smallest_size,
)

#: face motion (ARKit std) of each system's face: the observer prefers the livelier face
FACE_STD = {"strong": 0.08, "mid": 0.03, "weak": 0.015, "still": 0.002}
#: coupling difference of each appropriateness system's matched face over its mismatched one
MATCHED = {"strong": 0.1, "weak": 0.02}
CLIPS = ("clip_0", "clip_1", "clip_2")
QUESTIONS = ("naturalness", "engagement")


def _stim(stimuli: list, pair: str, experiment: str | None, kind: str, clip: str, method: str,
          baseline: str) -> None:
    for side in ("A", "B"):
        sid = f"{len(stimuli):03d}"
        a, b = (method, baseline) if side == "A" else (baseline, method)
        stimuli.append({"id": sid, "pair": pair, "experiment": experiment, "kind": kind, "clip": clip,
                        "side_a": a, "side_b": b, "method_side": side, "baseline": baseline,
                        "file": f"videos/{sid}.mp4", "poster": None, "duration_s": 1.0, "frames": 30,
                        "fps": 30, "width": 96, "height": 48, "bytes": 1000, "sha256": sid.rjust(64, "0")})


def write_planted_package(root: Path) -> Path:
    """A tournament of four systems and an appropriateness test of two, three clips, one catch."""
    stimuli: list[dict] = []
    audit = []
    for clip in CLIPS:
        for m, b in combinations(FACE_STD, 2):
            pair = f"tournament:{clip}:{m}~{b}"
            _stim(stimuli, pair, "tournament", "main", clip, m, b)
            audit.append({"pair": pair, "experiment": "tournament", "kind": "main", "clip": clip, "method": m,
                          "baseline": b, "face_std_method": FACE_STD[m], "face_std_baseline": FACE_STD[b]})
        for system, coupling in MATCHED.items():
            pair = f"appropriateness:{clip}:{system}"
            _stim(stimuli, pair, "appropriateness", "main", clip, system, f"misaligned:{system}")
            audit.append({"pair": pair, "experiment": "appropriateness", "kind": "main", "clip": clip,
                          "method": system, "baseline": f"misaligned:{system}", "face_std_method": FACE_STD[system],
                          "face_std_baseline": FACE_STD[system], "coupling_difference": coupling})
    _stim(stimuli, "catch:clip_c", None, "catch", "clip_c", "aligned", "step")
    audit.append({"pair": "catch:clip_c", "experiment": "", "kind": "catch", "clip": "clip_c", "method": "aligned",
                  "baseline": "step", "face_std_method": 0.03, "face_std_baseline": 0.03, "jerk_ratio": 20.0})
    manifest = {
        "format": 1,
        "study": {"id": "planted", "title": "Planted systems",
                  "questions": [{"id": q, "text": f"Which is better ({q})?"} for q in QUESTIONS],
                  "scale": [{"value": v, "label": v} for v in
                            ("strongly_a", "slightly_a", "no_difference", "slightly_b", "strongly_b")],
                  "presentation": {"main_trials": 4, "catch_trials": 1, "seed": 5, "randomize_order": True,
                                   "randomize_sides": True}},
        "experiments": [
            {"name": "tournament", "method": "systems", "baseline": "systems", "clips": list(CLIPS),
             "derangement": None, "design": "tournament", "systems": list(FACE_STD)},
            {"name": "appropriateness", "method": "aligned", "baseline": "misaligned", "clips": list(CLIPS),
             "derangement": {c: CLIPS[(i + 1) % 3] for i, c in enumerate(CLIPS)}, "design": "appropriateness",
             "systems": list(MATCHED)}],
        "stimuli": stimuli,
        "practice": {"id": "practice", "file": "videos/practice.mp4", "poster": None, "duration_s": 1.0,
                     "frames": 30, "width": 96, "height": 48, "sha256": "f" * 64},
        "seeds": {"build": 0, "presentation": 5},
        "versions": {"toolkit": "0.1.0"},
        "study_file": "# written by tests/test_predict_power.py\n",
    }
    root.mkdir(parents=True, exist_ok=True)
    (root / "manifest.json").write_text(json.dumps(manifest))
    (root / "audit").mkdir(exist_ok=True)
    columns = ["pair", "experiment", "kind", "clip", "method", "baseline", "face_std_method", "face_std_baseline",
               "coupling_difference", "jerk_ratio", "flags"]
    with (root / "audit" / "audit.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, columns, restval="")
        w.writeheader()
        w.writerows(audit)
    return root


@pytest.fixture(scope="module")
def package(tmp_path_factory) -> Path:
    return write_planted_package(tmp_path_factory.mktemp("planted") / "pkg")


SEARCH = {"settings": ObserverSettings(), "experiments": ["tournament", "appropriateness"], "sims": 5,
          "seed": 3, "n_boot": 480}
SIZES = (6, 24)


def test_subsampling_the_largest_set_gives_the_per_n_simulations_answers(package):
    fast = SubsampledPower(package, SIZES[-1], **SEARCH)
    gc.freeze()  # statsmodels' Holm runs gc.collect() on every call: speed only
    try:
        full = {n: simulated_power(package, n, **SEARCH) for n in SIZES}
    finally:
        gc.unfreeze()
    shares = set()
    for n in SIZES:
        assert fast(n).keys() == full[n].keys()
        for key, share in full[n].items():
            # the same observers and the same bootstrap draws, so the same studies separate:
            # the shares agree exactly, not only within the 1/sims resolution of the simulation
            assert fast(n)[key] == share, (n, key)
            shares.add(share)
    assert len(full[SIZES[0]]) == len(QUESTIONS) * (6 + 2)  # 6 tournament pairs, 2 systems per question
    assert 0.0 in shares and 1.0 in shares and len(shares) >= 3  # the planted range
    for key in full[SIZES[-1]]:
        assert smallest_size(fast, key, SIZES) == smallest_size(full.__getitem__, key, SIZES)


def test_the_search_has_the_resamples_a_four_system_tournament_needs(package):
    # Holm over six pairs: with 200 resamples no p goes below 6 * 2 / 201 > 0.05 (the search before
    # issue 39 found no pair separable at any N); with search_resamples' 480 the planted one is
    assert search_resamples(package, SEARCH["experiments"]) == 480
    clear = ("tournament", "naturalness", frozenset(("strong", "still")))
    few = SubsampledPower(package, 24, **{**SEARCH, "n_boot": 200})
    assert all(share == 0.0 for key, share in few(24).items() if key[0] == "tournament")
    enough = SubsampledPower(package, 24, **SEARCH)
    assert enough(24)[clear] == 1.0


def test_a_subsample_larger_than_the_simulated_set_is_refused(package):
    fast = SubsampledPower(package, 8, **{**SEARCH, "sims": 1})
    with pytest.raises(ValueError, match="N = 12 is outside 1..8"):
        fast(12)


def test_holm_is_statsmodels_holm():
    rng = np.random.default_rng(0)
    for m in (1, 2, 6):
        p = np.round(rng.uniform(0, 0.2, m), 2)  # rounded: ties included
        assert np.allclose(holm(p), multipletests(p, method="holm")[1], rtol=0, atol=1e-15)


def test_a_package_without_pairwise_experiments_predicts_no_pairwise_table(package):
    from toolkit.predict import COLUMNS, predict

    table = predict(package, participants=4)
    assert table.empty and list(table.columns) == list(COLUMNS)
