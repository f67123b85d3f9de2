"""``analysis.tournament_plots``: a Bradley-Terry interval that does not hold its point estimate (a
small participant bootstrap's percentile interval can miss it) still draws, with no negative arm."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from analysis.tournament_plots import bt_figure  # noqa: E402


def test_an_interval_beside_its_estimate_draws_with_a_zero_arm():
    bt = pd.DataFrame({"experiment": "t", "question": "naturalness", "system": ["truth", "b2f", "static"],
                       "score": [1.5, 0.1, -1.6], "ci_low": [1.7, -0.5, -2.0], "ci_high": [2.9, 0.6, -1.7],
                       "n_participants": 12})
    fig = bt_figure(bt, "t")
    (ax,) = fig.axes
    segments = [seg for coll in ax.collections for seg in coll.get_segments()]
    spans = sorted((float(s[0][0]), float(s[1][0])) for s in segments)
    assert (-0.5, 0.6) in spans  # an interval that holds its estimate, as given
    assert spans[0] == (-2.0, -1.6)  # static: its interval ends below the estimate, the upper arm is zero
    assert (1.5, 2.9) in spans  # truth's interval lies above its estimate: the lower arm is zero
    assert all(np.isfinite(v) for s in spans for v in s)
