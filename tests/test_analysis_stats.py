"""Statistics against direct scipy/statsmodels calls, Holm by hand, and the ordinal model's
recovery of a known effect from simulated data."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats
from statsmodels.miscmodels.ordinal_model import OrderedModel

from analysis.ordinal import ORDER, fit_ordinal
from analysis.schema import validate_responses
from analysis.simulate import THRESHOLDS, build_responses, simulate_responses
from analysis.stats import (
    holm,
    participant_scores,
    preference_stats,
    rank_biserial,
    side_bias,
    sign_test,
    signed_rank_test,
    wilcoxon_test,
)

# the favours-A score of each answer, written out independently of analysis.remap
A = {"strongly_a": 2, "slightly_a": 1, "no_difference": 0, "slightly_b": -1, "strongly_b": -2}


@pytest.fixture(scope="module")
def sim() -> pd.DataFrame:
    return validate_responses(simulate_responses(
        n_participants=20, experiments=("static", "misaligned"), sd_participant=0.8,
        effects={"naturalness": 0.1, "engagement": 0.4, "expressiveness": 0.9}, seed=3))


def _means_by_hand(data: pd.DataFrame) -> pd.DataFrame:
    main = data[data["kind"] == "main"].copy()
    main["s"] = main["response"].map(A) * np.where(main["method_side"] == "A", 1, -1)
    return main.groupby(["experiment", "question", "participant"], sort=False)["s"].agg(
        ["mean", lambda s: np.sign((s > 0).sum() - (s < 0).sum())]).reset_index()


def test_participant_scores_by_hand():
    rows = [{"participant": "p1", "trial": t, "method_side": s, "response": r,
             "question": "naturalness"} for t, s, r in
            ((1, "A", "strongly_a"), (2, "B", "strongly_a"), (3, "B", "slightly_b"),
             (4, "A", "no_difference"))]
    sc = participant_scores(validate_responses(build_responses(rows)))
    # by hand: +2, -2, +1, 0 -> mean 0.25, 2 for the method, 1 for the baseline, sign +1
    assert sc[["n", "mean_score", "n_method", "n_baseline", "net_sign"]].iloc[0].tolist() == [
        4, 0.25, 2, 1, 1]


@pytest.mark.parametrize("zero_method", ["wilcox", "pratt", "zsplit"])
def test_wilcoxon_matches_scipy(sim, zero_method):
    ours = wilcoxon_test(participant_scores(sim), zero_method=zero_method, n_boot=50)
    hand = _means_by_hand(sim)
    for row in ours.itertuples():
        x = hand.loc[(hand["experiment"] == row.experiment) & (hand["question"] == row.question),
                     "mean"].to_numpy()
        assert row.n_participants == len(x) == 20
        assert row.n_zero == int((x == 0).sum())
        assert row.wilcoxon_W == pytest.approx(stats.wilcoxon(x, zero_method=zero_method).statistic)
        # 20 participants with ties: scipy's normal approximation is close to our exact p
        approx = stats.wilcoxon(x, zero_method=zero_method, method="asymptotic").pvalue
        assert row.wilcoxon_p == pytest.approx(approx, rel=0.25, abs=0.01)


@pytest.mark.parametrize("zero_method", ["wilcox", "pratt", "zsplit"])
def test_signed_rank_exact_p_matches_scipy_permutation(zero_method):
    rng = np.random.default_rng(1)
    for _ in range(4):
        x = rng.integers(-4, 9, size=8) / 4  # ties and zeros
        if not np.any(x != 0):
            continue
        w, p = signed_rank_test(x, zero_method)
        direct = stats.wilcoxon(x, zero_method=zero_method, method=stats.PermutationMethod())
        assert p == pytest.approx(direct.pvalue, rel=1e-9)
        assert w == pytest.approx(stats.wilcoxon(x, zero_method=zero_method).statistic)


def test_signed_rank_exact_p_without_ties_matches_scipy_exact():
    x = np.array([0.3, -1.2, 0.8, 2.1, 1.7, -0.4, 0.9, 1.1, 0.05, 2.6, -0.7, 1.4])
    w, p = signed_rank_test(x)
    direct = stats.wilcoxon(x, method="exact")
    assert (w, p) == pytest.approx((direct.statistic, direct.pvalue), rel=1e-12)
    assert np.isnan(signed_rank_test(np.zeros(4))[1])


def test_rank_biserial_by_hand():
    x = np.array([1, -0.5, 0.25, 0, 2, 1])
    # by hand (zeros dropped): |x| ranks .25->1, .5->2, 1,1->3.5, 2->5; R+ = 13, R- = 2
    assert rank_biserial(x) == pytest.approx((13 - 2) / 15)
    # scipy's W for the same data is min(R+, R-) = 2
    assert stats.wilcoxon(x).statistic == 2
    # zsplit: zero ranked 1, .25->2, .5->3, 1,1->4.5, 2->6; R+ = 2+4.5+4.5+6 = 17, R- = 3
    assert rank_biserial(x, "zsplit") == pytest.approx((17 - 3) / 21)
    assert rank_biserial(np.array([1.0, 2.0])) == 1.0


def test_rank_biserial_ci_contains_estimate(sim):
    out = wilcoxon_test(participant_scores(sim), n_boot=200, seed=2)
    assert (out["rb_ci_low"] <= out["rank_biserial"] + 1e-12).all()
    assert (out["rank_biserial"] <= out["rb_ci_high"] + 1e-12).all()


def test_sign_test_matches_binomtest(sim):
    ours = sign_test(participant_scores(sim))
    hand = _means_by_hand(sim)
    for row in ours.itertuples():
        s = hand.loc[(hand["experiment"] == row.experiment) & (hand["question"] == row.question),
                     "<lambda_0>"].to_numpy()
        n_pos, n_neg = int((s > 0).sum()), int((s < 0).sum())
        assert (row.sign_n_pos, row.sign_n_neg, row.sign_n_tie) == (n_pos, n_neg, 20 - n_pos - n_neg)
        assert row.sign_p == pytest.approx(stats.binomtest(n_pos, n_pos + n_neg, 0.5).pvalue)


def test_holm_by_hand():
    # Holm step-down by hand: sorted 0.01, 0.03, 0.04 -> 3*0.01, 2*0.03, max(1*0.04, 0.06)
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    # not Holm-Sidak (statsmodels' default): 1 - (1 - 0.01)**3 = 0.0297
    assert holm([0.01, 0.5, 0.9])[0] == pytest.approx(0.03)
    assert np.isnan(holm([np.nan, 0.02])[0]) and holm([np.nan, 0.02])[1] == 0.02


def _holm_manual(p: np.ndarray) -> np.ndarray:
    order = np.argsort(p)
    m = len(p)
    adj = np.maximum.accumulate([(m - i) * p[j] for i, j in enumerate(order)])
    out = np.empty(m)
    out[order] = np.minimum(adj, 1)
    return out


def test_preference_stats_holm_per_experiment(sim):
    st = preference_stats(sim, n_boot=50)
    assert len(st) == 6
    for _, g in st.groupby("experiment"):
        for test in ("wilcoxon_p", "sign_p", "model_p"):
            assert g[f"{test}_holm"].to_numpy() == pytest.approx(_holm_manual(g[test].to_numpy()))
    every = preference_stats(sim, n_boot=50, holm_family="all", model=False)
    assert every["wilcoxon_p_holm"].to_numpy() == pytest.approx(
        _holm_manual(every["wilcoxon_p"].to_numpy()))
    assert "model_beta" not in every.columns


def test_side_bias_by_hand():
    rows = [{"participant": p, "trial": t, "method_side": s, "response": r,
             "question": "naturalness"} for p, t, s, r in
            (("p1", 1, "A", "strongly_a"), ("p1", 2, "B", "strongly_a"),
             ("p1", 3, "B", "slightly_b"), ("p1", 4, "A", "no_difference"),
             ("p2", 1, "A", "slightly_b"), ("p2", 2, "B", "strongly_b"),
             ("p2", 3, "A", "slightly_a"), ("p2", 4, "B", "slightly_a"))]
    b = side_bias(validate_responses(build_responses(rows))).iloc[0]
    # by hand: 7 answers favour a side, 4 of them A (p1 t1, t2; p2 t3, t4)
    assert (b["n_sided"], b["n_favours_a"]) == (7, 4)
    direct = stats.binomtest(4, 7, 0.5)
    assert b["binom_p"] == pytest.approx(direct.pvalue)
    ci = direct.proportion_ci(method="exact")
    assert (b["ci_low"], b["ci_high"]) == pytest.approx((ci.low, ci.high))
    assert b["frac_method_on_a"] == 0.5


def _model_frame(data):
    main = data[(data["kind"] == "main") & (data["question"] == "naturalness")]
    return main.reset_index(drop=True)


def test_ordinal_recovers_known_effect():
    # Data generated exactly from the model (no random effects): beta = 0.7, side-A bias 0.3,
    # so the fitted thresholds are THRESHOLDS - 0.3 (see analysis.simulate).
    data = validate_responses(simulate_responses(
        n_participants=250, n_catch=0, questions=("naturalness",), effects={"naturalness": 0.7},
        position_bias=0.3, seed=11))
    fit = fit_ordinal(_model_frame(data))
    assert fit["converged"]
    assert abs(fit["beta"] - 0.7) < 2.5 * fit["se"]
    assert fit["ci_low"] < 0.7 < fit["ci_high"]
    assert np.allclose(fit["thresholds"], np.array(THRESHOLDS) - 0.3, atol=0.2)
    assert fit["p"] < 1e-6 and fit["n_clusters"] == 250
    null = fit_ordinal(_model_frame(validate_responses(simulate_responses(
        n_participants=60, n_catch=0, questions=("naturalness",), seed=12))))
    assert abs(null["beta"]) < 2.5 * null["se"]


def test_ordinal_cluster_se_is_the_sandwich():
    data = _model_frame(validate_responses(simulate_responses(
        n_participants=40, n_catch=0, questions=("naturalness",), effects={"naturalness": 0.5},
        sd_participant=1.0, seed=5)))
    fit = fit_ordinal(data)
    # the same model by hand: OrderedModel + the CR1 sandwich with participants as clusters
    y = pd.Categorical(data["response"], categories=list(ORDER), ordered=True).codes
    x = np.where(data["method_side"] == "A", 1.0, -1.0)[:, None]
    model = OrderedModel(y, x, distr="logit")
    res = model.fit(method="bfgs", disp=False, maxiter=500)
    assert fit["beta"] == pytest.approx(res.params[0], rel=1e-4)
    g = pd.factorize(data["participant"])[0]
    scores = model.score_obs(res.params)
    per_cluster = np.zeros((g.max() + 1, scores.shape[1]))
    np.add.at(per_cluster, g, scores)
    bread = np.linalg.inv(-model.hessian(res.params))
    n_g, n, k = g.max() + 1, len(y), len(res.params)
    cov = bread @ per_cluster.T @ per_cluster @ bread * n_g / (n_g - 1) * (n - 1) / (n - k)
    assert fit["se"] == pytest.approx(np.sqrt(cov[0, 0]), rel=1e-3)
    # participants who differ in their preference make answers within a participant
    # correlated: the clustered SE is larger than the naive model-based one
    assert fit["se"] > 1.2 * res.bse[0]


def test_ordinal_degenerate_inputs_give_nan():
    rows = [{"participant": "p1", "trial": t, "method_side": "A", "response": "strongly_a",
             "question": "naturalness"} for t in (1, 2)]
    fit = fit_ordinal(validate_responses(build_responses(rows)))
    assert np.isnan(fit["beta"]) and not fit["converged"] and "fewer than 10" in fit["note"]
    # 12 participants who always favour the method: with the method on A they answer A, on B
    # they answer B -> the two sides' answers do not overlap (separation, beta infinite)
    rows = [{"participant": f"p{i}", "trial": t, "method_side": side, "question": "naturalness",
             "response": {"A": "slightly_a", "B": "strongly_b"}[side]}
            for i in range(12) for t, side in ((1, "A"), (2, "B"))]
    fit = fit_ordinal(validate_responses(build_responses(rows)))
    assert np.isnan(fit["beta"]) and fit["note"].startswith("separation")


@pytest.mark.parametrize("zero_method", ["wilcox", "pratt", "zsplit"])
def test_vectorized_rank_biserial_matches_the_plain_one(zero_method):
    from analysis.stats import _rank_biserial_rows

    rng = np.random.default_rng(0)
    x = rng.integers(-2, 3, size=(30, 9)) / 4  # many zeros and ties
    plain = np.array([rank_biserial(row, zero_method) for row in x])
    assert _rank_biserial_rows(x, zero_method) == pytest.approx(plain, nan_ok=True)


def test_signed_rank_large_n_uses_the_normal_approximation():
    from analysis.stats import EXACT_MAX

    rng = np.random.default_rng(0)
    # no zeros, many ties, a small effect: p-values in the body of the distribution
    x = rng.integers(1, 5, size=EXACT_MAX + 20) * rng.choice([-1, 1], p=[0.45, 0.55],
                                                              size=EXACT_MAX + 20) / 4
    direct = stats.wilcoxon(x, method="asymptotic")
    assert signed_rank_test(x) == pytest.approx((direct.statistic, direct.pvalue))
    # just below the limit the exact p is close to the (accurate at this n) approximation
    y = x[:EXACT_MAX]
    assert 0.001 < signed_rank_test(y)[1] < 0.5
    assert signed_rank_test(y)[1] == pytest.approx(
        stats.wilcoxon(y, method="asymptotic").pvalue, rel=0.05)


def test_wilcoxon_with_only_zero_scores_gives_nan_ci_without_warnings():
    # every participant answered "no difference": the rank-biserial and its CI are undefined
    scores = pd.DataFrame({"experiment": "e", "question": "q", "participant": [f"p{i}" for i in range(5)],
                           "n": 4, "mean_score": 0.0, "n_method": 0, "n_baseline": 0, "net_sign": 0})
    out = wilcoxon_test(scores, n_boot=50, seed=0)
    assert np.isnan(out["rb_ci_low"]).all() and np.isnan(out["rb_ci_high"]).all()
