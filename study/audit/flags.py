"""The audit's flags: which pairs cannot show what their experiment asks about (``docs/audit.md``)."""

from __future__ import annotations

from typing import Any

from study.stimuli.config import AuditConfig

#: baseline conditions whose face is the neutral face (it must not move)
STILL_CONDITIONS: tuple[str, ...] = ("static", "step")
#: what each baseline condition's experiment is about: the measures that must differ
MEASURE_OF: dict[str, str] = {"static": "face motion", "misaligned": "body-face coupling",
                              "step": "pose-hold jerk"}


def _gt(value: Any) -> bool:
    return value is not None and value == value  # not None, not NaN


def indistinguishable(row: dict[str, Any], cfg: AuditConfig) -> bool:
    """Whether the pair's sides do not differ on the measure of its experiment."""
    base = row["baseline"]
    if base in ("static", "instructed"):
        still = row["face_std_difference"] < cfg.min_face_std_difference
        if _gt(row.get("screen_difference")):
            still = still or row["screen_difference"] < cfg.min_screen_difference
        return bool(still)
    if base == "misaligned":
        return bool(row["coupling_difference"] < cfg.min_coupling_difference)
    if base == "step":
        return bool(not _gt(row.get("jerk_ratio")) or row["jerk_ratio"] < cfg.min_step_jerk_ratio)
    # a custom pair of conditions: distinguishable on either measure
    return bool(row["face_std_difference"] < cfg.min_face_std_difference
                and row["coupling_difference"] < cfg.min_coupling_difference)


def flag_row(row: dict[str, Any], cfg: AuditConfig) -> dict[str, Any]:
    """The flag columns of one audit row: ``indistinguishable``, ``static_moves``,
    ``step_not_jerky``, ``screen_frozen`` and ``flags`` (their names, ``;``-separated)."""
    out = {"indistinguishable": indistinguishable(row, cfg)}
    out["static_moves"] = bool(row["baseline"] in STILL_CONDITIONS
                               and row["face_std_baseline"] > cfg.static_max_face_std)
    out["step_not_jerky"] = bool(row["baseline"] == "step" and (
        not _gt(row.get("jerk_ratio")) or row["jerk_ratio"] < cfg.min_step_jerk_ratio))
    frozen = False
    for side in ("method", "baseline"):
        energy = row.get(f"screen_energy_{side}")
        if _gt(energy) and row[f"face_std_{side}"] > cfg.static_max_face_std:
            frozen = frozen or energy < cfg.min_screen_energy
    out["screen_frozen"] = bool(frozen)
    out["flags"] = ";".join(k for k, v in out.items() if v)
    return out
