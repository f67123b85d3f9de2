"""How far a body lies outside a checkpoint's training bodies.

A model sees its body input standardised with the training statistics; a body whose features lie
many standard deviations out (captured motion on a model trained on procedural bodies only) drives
it where it never learned anything — typically to a still face. :func:`ood_report` measures that
share, and every generation (``b2f generate``, ``b2f study build``, ``b2f study audit``,
``b2f study check``) reports it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from contracts.ood import OOD_Z as Z_OUT
from contracts.ood import out_of_range


@dataclass(frozen=True)
class OODReport:
    """``share``: fraction of the clip's feature values beyond ``Z_OUT`` sigma; ``max_z``: the
    largest |z|; ``worst_feature``: the column with the most out-of-range values."""

    share: float
    max_z: float
    worst_feature: int

    @property
    def out_of_range(self) -> bool:
        return out_of_range(self.share)

    def to_dict(self) -> dict:
        return {k: round(v, 5) if isinstance(v, float) else v for k, v in asdict(self).items()}


def ood_report(body: np.ndarray, mean: np.ndarray, std: np.ndarray) -> OODReport:
    """The OOD report of body features ``(T, D)`` against training ``mean``/``std`` ``(D,)``."""
    z = np.abs((np.asarray(body, np.float64) - np.asarray(mean, np.float64)) / np.asarray(std, np.float64))
    out = z > Z_OUT
    return OODReport(float(out.mean()), float(z.max()) if z.size else 0.0, int(out.sum(0).argmax()) if z.size else -1)


def describe(report: OODReport) -> str:
    """One phrase for logs and warnings."""
    return (f"{100 * report.share:.1f} % of its body feature values lie beyond {Z_OUT:g} sigma of the model's "
            f"training bodies (max {report.max_z:.0f} sigma)")
