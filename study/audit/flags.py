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


def frozen_on_screen(row: dict[str, Any], cfg: AuditConfig, side: str) -> bool:
    """Whether ``side``'s face moves in the data but its inset hardly changes on screen (only
    when the video was decoded)."""
    energy = row.get(f"screen_energy_{side}")
    return bool(_gt(energy) and row[f"face_std_{side}"] > cfg.static_max_face_std
                and energy < cfg.min_screen_energy)


def indistinguishable(row: dict[str, Any], cfg: AuditConfig) -> bool:
    """Whether the pair's sides do not differ on the measure of its experiment.

    A static pair differs when the method's face moves more than the still one *or* looks
    different from it (``face_distance``: a held smile beside the neutral face), both measured on
    the face parameters, so arms crossing the inset cannot hide the difference; it is
    indistinguishable after all when the method's moving face is frozen on screen."""
    base = row["baseline"]
    if base in ("static", "instructed"):
        same = (row["face_std_difference"] < cfg.min_face_std_difference
                and row["face_distance"] < cfg.min_face_distance)
        return bool(same or frozen_on_screen(row, cfg, "method"))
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
    out["screen_frozen"] = any(frozen_on_screen(row, cfg, side) for side in ("method", "baseline"))
    out["flags"] = ";".join(k for k, v in out.items() if v)
    return out
