"""The audit's out-of-range report: clips whose bodies lie outside the checkpoint's training bodies
(as the build measured them, ``manifest.clips.<id>.ood``; :mod:`b2f.inference.ood`)."""

from __future__ import annotations

from typing import Any

from contracts.ood import OOD_WARN_SHARE, OOD_Z, out_of_range


def clip_ood(manifest: Any) -> dict[str, float]:
    """Clip id -> share of its body feature values beyond 4 sigma of the checkpoint's training
    bodies (the manifest's ``clips.<id>.ood``; clips the build could not tell are left out)."""
    return {cid: float(rec.ood["share"]) for cid, rec in sorted((manifest.clips or {}).items())
            if rec.ood and rec.ood.get("share") is not None}


def ood_line(ood: dict[str, float]) -> str:
    """The audit's out-of-range sentence ('' when every clip is in the model's range)."""
    out = {c: v for c, v in ood.items() if out_of_range(v)}
    if not out:
        return ""
    worst = ", ".join(f"{c} {100 * v:.0f} %" for c, v in sorted(out.items(), key=lambda kv: -kv[1])[:5])
    return (f"{len(out)} of {len(ood)} clips out of the model's range (> {100 * OOD_WARN_SHARE:g} % of body "
            f"feature values beyond {OOD_Z:g} sigma: {worst}); their B2F faces may stand still")
