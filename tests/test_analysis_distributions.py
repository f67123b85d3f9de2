"""A/B re-mapping on each side, counts, percentages, net preference and its cluster bootstrap."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from analysis.distributions import (
    clip_table,
    cluster_bootstrap,
    group_seed,
    net_preference,
    preference_table,
)
from analysis.remap import remap_responses
from analysis.schema import validate_responses
from analysis.simulate import build_responses

# (participant, trial, method_side, response) -> method-side category worked out by hand
HAND = [
    ("p1", 1, "A", "strongly_a", "strongly_method"),
    ("p1", 2, "B", "strongly_a", "strongly_baseline"),
    ("p1", 3, "B", "slightly_b", "slightly_method"),
    ("p1", 4, "A", "no_difference", "no_difference"),
    ("p2", 1, "A", "slightly_b", "slightly_baseline"),
    ("p2", 2, "B", "strongly_b", "strongly_method"),
    ("p2", 3, "A", "slightly_a", "slightly_method"),
    ("p2", 4, "B", "slightly_a", "slightly_baseline"),
    ("p3", 1, "A", "strongly_a", "strongly_method"),
    ("p3", 2, "B", "strongly_b", "strongly_method"),
    ("p3", 3, "A", "slightly_a", "slightly_method"),
    ("p3", 4, "B", "no_difference", "no_difference"),
]


def _hand_data() -> pd.DataFrame:
    rows = [{"participant": p, "trial": t, "method_side": s, "response": r,
             "question": "naturalness", "clip": f"clip_{t}"} for p, t, s, r, _ in HAND]
    # a second question where everyone answers "no difference", and a catch trial to be ignored
    rows += [{"participant": p, "trial": t, "method_side": s, "response": "no_difference",
              "question": "expressiveness", "clip": f"clip_{t}"} for p, t, s, _, _ in HAND]
    rows += [{"participant": "p1", "trial": 5, "kind": "catch", "method_side": "A",
              "response": "strongly_b", "question": "naturalness", "clip": "catch_1"}]
    return validate_responses(build_responses(rows))


@pytest.mark.parametrize(("side", "response", "category", "score"), [
    ("A", "strongly_a", "strongly_method", 2), ("A", "slightly_a", "slightly_method", 1),
    ("A", "no_difference", "no_difference", 0), ("A", "slightly_b", "slightly_baseline", -1),
    ("A", "strongly_b", "strongly_baseline", -2),
    ("B", "strongly_a", "strongly_baseline", -2), ("B", "slightly_a", "slightly_baseline", -1),
    ("B", "no_difference", "no_difference", 0), ("B", "slightly_b", "slightly_method", 1),
    ("B", "strongly_b", "strongly_method", 2),
])
def test_remap_each_side(side, response, category, score):
    out = remap_responses(pd.DataFrame({"response": [response], "method_side": [side]}))
    assert out["category"].iloc[0] == category and out["score"].iloc[0] == score


def test_remap_hand_table():
    out = remap_responses(_hand_data())
    nat = out[(out["question"] == "naturalness") & (out["kind"] == "main")]
    assert nat["category"].astype(str).tolist() == [h[4] for h in HAND]


def test_preference_counts_and_percents():
    prefs = preference_table(_hand_data()).set_index(["question", "category"])
    # by hand over the 12 naturalness answers of HAND (the catch trial is not counted)
    expected = {"strongly_method": 4, "slightly_method": 3, "no_difference": 2,
                "slightly_baseline": 2, "strongly_baseline": 1}
    for category, count in expected.items():
        assert prefs.loc[("naturalness", category), "count"] == count
        assert prefs.loc[("naturalness", category), "percent"] == pytest.approx(100 * count / 12)
    # all five categories present, zeros included, in scale order
    expr = prefs.loc["expressiveness"]
    assert expr.index.tolist() == list(expected)
    assert expr["count"].tolist() == [0, 0, 12, 0, 0]
    assert expr["percent"].tolist() == [0.0, 0.0, 100.0, 0.0, 0.0]
    assert list(preference_table(_hand_data()).columns) == [
        "experiment", "question", "category", "count", "percent"]


def test_net_preference_by_hand():
    net = net_preference(_hand_data(), n_boot=200, seed=1).set_index("question")
    row = net.loc["naturalness"]
    # by hand: 7 method, 3 baseline, 2 no difference of 12 answers, 3 participants
    assert row["n_answers"] == 12 and row["n_participants"] == 3
    assert row["pct_method"] == pytest.approx(700 / 12)
    assert row["pct_baseline"] == pytest.approx(300 / 12)
    assert row["pct_no_difference"] == pytest.approx(200 / 12)
    assert row["net"] == pytest.approx(400 / 12)
    # bootstrap over 3 participants: per-participant nets are p1 25, p2 0, p3 75; every
    # resample's pooled net lies between 0 and 75 (equal cluster sizes)
    assert 0 <= row["net_ci_low"] <= row["net"] <= row["net_ci_high"] <= 75
    assert net.loc["expressiveness", ["net", "net_ci_low", "net_ci_high"]].tolist() == [0, 0, 0]


def test_cluster_bootstrap_resamples_participants():
    per = np.array([[2, 1, 4], [2, 2, 4], [3, 0, 4]], dtype=float)  # p1, p2, p3 of HAND
    lo, hi = cluster_bootstrap(per, lambda t: 100 * (t[:, 0] - t[:, 1]) / t[:, 2], 500,
                               group_seed(1, "static", "naturalness"))
    # the same draws by hand: indices of whole participants, then pooled net
    rng = group_seed(1, "static", "naturalness")
    idx = rng.integers(0, 3, size=(500, 3))
    tot = per[idx].sum(axis=1)
    values = 100 * (tot[:, 0] - tot[:, 1]) / tot[:, 2]
    assert (lo, hi) == tuple(np.percentile(values, [2.5, 97.5]))
    # and net_preference uses exactly this computation
    net = net_preference(_hand_data(), n_boot=500, seed=1).set_index("question")
    assert net.loc["naturalness", ["net_ci_low", "net_ci_high"]].tolist() == [lo, hi]


def test_bootstrap_is_seeded():
    a = net_preference(_hand_data(), n_boot=300, seed=5)
    b = net_preference(_hand_data(), n_boot=300, seed=5)
    pd.testing.assert_frame_equal(a, b)


def test_clip_table():
    clips = clip_table(_hand_data())
    nat = clips[clips["question"] == "naturalness"].set_index("clip")
    # clip_1 (trial 1): p1 +2, p2 -1, p3 +2 -> 2 of 3 method, 1 of 3 baseline
    assert nat.loc["clip_1", "n_answers"] == 3
    assert nat.loc["clip_1", "net"] == pytest.approx(100 / 3)
    # clip_2: p1 -2, p2 +2, p3 +2 -> net 33.3; clip_4: p1 0, p2 -1, p3 0 -> net -33.3
    assert nat.loc["clip_2", "net"] == pytest.approx(100 / 3)
    assert nat.loc["clip_4", "net"] == pytest.approx(-100 / 3)


# The paper's reported percentages (Perceptual Study section), 30 retained participants x 8 main
# trials = 240 answers per question. Counts that reproduce them: 40/240 = 16.7 %, 60/240 = 25.0 %
# etc. Categories the paper does not report are filled in arbitrarily (marked "free") so each
# row sums to 240.
PAPER = {
    # experiment, question: (strongly_m, slightly_m, no_diff, slightly_b, strongly_b)
    ("static", "expressiveness"): (40, 60, 100, 30, 10),   # 16.7 % strongly, 25.0 % slightly
    ("static", "engagement"): (27, 40, 124, 39, 10),       # 67 -> 27.9 % for B2F, 124 -> 51.7 %
    ("static", "naturalness"): (24, 40, 111, 45, 20),      # 64 -> 26.7 % (paper 26.6), 65 -> 27.1 %
    ("misaligned", "expressiveness"): (61, 59, 79, 31, 10),  # 25.4 %, 24.6 %, 41 -> 17.1 %
    ("misaligned", "engagement"): (53, 56, 91, 30, 10),    # 22.1 %, 23.3 % (rest free)
    ("misaligned", "naturalness"): (61, 52, 87, 30, 10),   # 25.4 %, 21.7 % (rest free)
}
# inverse of the re-mapping, written out by hand: category -> A/B button on each side
TO_AB = {"A": {"strongly_method": "strongly_a", "slightly_method": "slightly_a",
               "no_difference": "no_difference", "slightly_baseline": "slightly_b",
               "strongly_baseline": "strongly_b"},
         "B": {"strongly_method": "strongly_b", "slightly_method": "slightly_b",
               "no_difference": "no_difference", "slightly_baseline": "slightly_a",
               "strongly_baseline": "strongly_a"}}


def test_paper_percentages_are_reproduced():
    cats = ["strongly_method", "slightly_method", "no_difference", "slightly_baseline",
            "strongly_baseline"]
    rows = []
    for (experiment, question), counts in PAPER.items():
        answers = [c for c, n in zip(cats, counts, strict=True) for _ in range(n)]
        assert len(answers) == 240
        for i, category in enumerate(answers):
            pid, trial = f"{experiment}-{i // 8}", i % 8 + 1
            side = "A" if (i + i // 8) % 2 else "B"  # both sides used for every category
            rows.append({"experiment": experiment, "participant": pid, "trial": trial,
                         "question": question, "method_side": side,
                         "response": TO_AB[side][category], "clip": f"clip_{trial}"})
    prefs = preference_table(validate_responses(build_responses(rows)))
    pct = prefs.set_index(["experiment", "question", "category"])["percent"].round(1)
    assert pct["static", "expressiveness", "strongly_method"] == 16.7
    assert pct["static", "expressiveness", "slightly_method"] == 25.0
    assert pct["static", "engagement", "no_difference"] == 51.7
    assert (pct["static", "engagement", "strongly_method"]
            + pct["static", "engagement", "slightly_method"]).round(1) == 27.9
    assert round(100 * 65 / 240, 1) == 27.1 == (pct["static", "naturalness", "slightly_baseline"]
                                                + pct["static", "naturalness",
                                                      "strongly_baseline"]).round(1)
    assert pct["misaligned", "expressiveness", "strongly_method"] == 25.4
    assert pct["misaligned", "expressiveness", "slightly_method"] == 24.6
    assert pct["misaligned", "engagement", "strongly_method"] == 22.1
    assert pct["misaligned", "engagement", "slightly_method"] == 23.3
    assert pct["misaligned", "naturalness", "strongly_method"] == 25.4
    assert pct["misaligned", "naturalness", "slightly_method"] == 21.7
    assert round(100 * 41 / 240, 1) == 17.1 == (
        pct["misaligned", "expressiveness", "slightly_baseline"]
        + pct["misaligned", "expressiveness", "strongly_baseline"]).round(1)
    n = prefs.groupby(["experiment", "question"])["count"].sum()
    assert (n == 240).all()
