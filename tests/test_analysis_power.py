"""Power simulator: calibrated under the null, monotone in N, seeded, same model as simulate."""

from __future__ import annotations

import pytest

from analysis.cli import main
from analysis.distributions import net_preference
from analysis.power import power_curve, simulate_power
from analysis.schema import validate_responses
from analysis.simulate import simulate_responses


@pytest.mark.parametrize("test", ["wilcoxon", "sign"])
def test_null_power_is_alpha(test):
    r = simulate_power(30, 8, 0.0, test=test, n_sims=400, seed=2)
    # 400 simulations: Monte Carlo SE of 0.05 is 0.011; tests may be conservative (discrete)
    assert 0.01 <= r["power"] <= 0.09
    assert r["mc_se"] == pytest.approx((r["power"] * (1 - r["power"]) / 400) ** 0.5)


def test_power_grows_with_participants_and_is_seeded():
    curve = power_curve([8, 40], 8, 0.4, sd_participant=0.5, n_sims=150, seed=4)
    assert curve["power"].iloc[0] < curve["power"].iloc[1]
    assert curve["power"].iloc[1] > 0.8
    again = power_curve([8], 8, 0.4, sd_participant=0.5, n_sims=150, seed=4)
    assert again["power"].iloc[0] == curve["power"].iloc[0]


def test_ordinal_power_runs():
    r = simulate_power(20, 6, 1.2, test="ordinal", sd_participant=0.0, n_sims=15, seed=1)
    assert r["power"] > 0.8


def test_power_model_matches_simulate_responses():
    # the same generative model: the mean net preference agrees (large samples)
    r = simulate_power(200, 8, 0.5, sd_participant=0.5, n_sims=40, seed=3)
    data = validate_responses(simulate_responses(
        n_participants=200, n_catch=0, questions=("naturalness",),
        effects={"naturalness": 0.5}, sd_participant=0.5, seed=3))
    row = net_preference(data, n_boot=300, seed=0).iloc[0]
    # mean_net averages 40 simulated studies, so it is far more precise than this one study:
    # the study's 95% cluster-bootstrap CI must contain it
    assert row["net_ci_low"] < r["mean_net"] < row["net_ci_high"]


def test_bad_power_settings():
    with pytest.raises(ValueError, match="test must be one of"):
        simulate_power(10, 8, 0.5, test="t")
    with pytest.raises(ValueError, match="n_participants >= 2"):
        simulate_power(1, 8, 0.5)


def test_power_cli(capsys):
    assert main(["power", "--participants", "10", "20", "--effect", "0.5", "--sims", "40"]) == 0
    out = capsys.readouterr().out
    assert "power" in out and len(out.strip().splitlines()) == 3
