"""The out-of-distribution thresholds every room reports a body against (:mod:`b2f.inference.ood`)."""

from __future__ import annotations

#: a standardised body feature value beyond this many standard deviations counts as out of range
OOD_Z = 4.0
#: a clip with more than this share of its feature values out of range is reported (warned)
OOD_WARN_SHARE = 0.02


def out_of_range(share: float) -> bool:
    """Whether a clip with this share of body feature values beyond :data:`OOD_Z` sigma is reported."""
    return share > OOD_WARN_SHARE
