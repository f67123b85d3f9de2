"""Cumulative-logit (proportional-odds) model of the A/B answer with participant-clustered SEs.

Model, for answer *i* of participant *p*: the A/B response ordered ``strongly_b < slightly_b <
no_difference < slightly_a < strongly_a`` has ``P(Y_i <= k) = logistic(theta_k - beta * x_i)``
with ``x_i = +1`` when the method was on side A and ``-1`` when on side B. ``beta`` is the shift of
the latent "favours A" variable towards the method's side (log cumulative odds); the thresholds
``theta_k`` absorb any position (side) bias. Inference uses the cluster-robust (sandwich)
covariance with participants as clusters (statsmodels ``cov_type="cluster"``), so several answers
from one participant are not treated as independent.
"""

from __future__ import annotations

import logging
import warnings

import numpy as np
import pandas as pd
from scipy import stats
from statsmodels.miscmodels.ordinal_model import OrderedModel

from analysis.remap import method_sign
from analysis.schema import RESPONSES

log = logging.getLogger(__name__)

#: below this many participants the model is not fitted (sandwich SEs need many clusters)
MIN_CLUSTERS = 10
#: response order of the model, lowest (favours B most) to highest (favours A most)
ORDER: tuple[str, ...] = tuple(reversed(RESPONSES))


def fit_ordinal(data: pd.DataFrame, *, subject: str = "participant", ci: float = 0.95) -> dict:
    """Fit the cumulative-logit model to one experiment x question's main answers.

    Parameters
    ----------
    data : rows with ``response``, ``method_side`` and ``subject``.
    subject : the clustering column.

    Returns
    -------
    dict with ``beta`` (log cumulative odds towards the method side), ``se`` (cluster-robust),
    ``ci_low``, ``ci_high``, ``z``, ``p``, ``odds_ratio`` (``exp(beta)``), ``thresholds`` (4,)
    (fewer if a response category was never used),
    ``n_clusters``, ``converged``, ``note``. NaNs (and the reason in ``note``) when the model
    cannot be estimated soundly: fewer than :data:`MIN_CLUSTERS` participants, one side or one
    answer only, or separation (the answers with the method on A and on B do not overlap).
    """
    nan = {"beta": np.nan, "se": np.nan, "ci_low": np.nan, "ci_high": np.nan, "z": np.nan,
           "p": np.nan, "odds_ratio": np.nan, "thresholds": np.full(4, np.nan),
           "n_clusters": int(data[subject].nunique()), "converged": False, "note": ""}
    y = pd.Categorical(data["response"], categories=list(ORDER), ordered=True)
    x = method_sign(data["method_side"]).to_numpy(dtype=float)
    if nan["n_clusters"] < MIN_CLUSTERS:
        return {**nan, "note": f"fewer than {MIN_CLUSTERS} participants: the cluster-robust "
                               "SE is unreliable"}
    if len(np.unique(x)) < 2 or len(np.unique(y.codes)) < 2:
        return {**nan, "note": "one side or one answer only"}
    on_a, on_b = y.codes[x > 0], y.codes[x < 0]
    if on_b.max() <= on_a.min() or on_a.max() <= on_b.min():
        # (quasi-)complete separation: the answers with the method on A and on B do not
        # overlap, so the likelihood grows without bound in beta
        return {**nan, "note": "separation: beta is not finite"}
    # OrderedModel needs every category observed; drop empty ones (thresholds merge).
    y = y.remove_unused_categories()
    groups = pd.factorize(data[subject])[0]
    model = OrderedModel(pd.Series(y), x[:, None], distr="logit")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # convergence chatter; checked below
        res = model.fit(method="bfgs", disp=False, maxiter=500, cov_type="cluster",
                        cov_kwds={"groups": groups})
    converged = bool(res.mle_retvals.get("converged", False))
    params, bse = np.asarray(res.params, dtype=float), np.asarray(res.bse, dtype=float)
    beta, se = float(params[0]), float(bse[0])
    zcrit = stats.norm.ppf(0.5 + ci / 2)
    thresholds = model.transform_threshold_params(params)[1:-1]
    return {"beta": beta, "se": se, "ci_low": beta - zcrit * se, "ci_high": beta + zcrit * se,
            "z": beta / se, "p": float(2 * stats.norm.sf(abs(beta / se))),
            "odds_ratio": float(np.exp(beta)), "thresholds": np.asarray(thresholds),
            "n_clusters": nan["n_clusters"], "converged": converged,
            "note": "" if converged else "did not converge"}
