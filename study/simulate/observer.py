"""The model observer: a simulated participant whose answers are caused by the stimuli.

An ordinal-logistic psychometric function of the stimulus audit's between-side differences
(``docs/audit.md``, "The model observer"). It answers from the audit alone (``PKG/audit/audit.csv``):
``b2f study predict`` uses it offline, the demo's crowd through the HIT server
(``study.simulate.http_participant``).
"""

from __future__ import annotations

import csv
import math
import random
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from study.simulate.policies import Policy

#: per-question weights ``(motion, coupling)`` of the observer's evidence; other questions: DEFAULT
OBSERVER_WEIGHTS: dict[str, tuple[float, float]] = {
    "naturalness": (1.0, 1.5),
    "engagement": (1.2, 1.0),
    "expressiveness": (1.5, 0.8),
}
DEFAULT_OBSERVER_WEIGHT: tuple[float, float] = (1.0, 1.0)
#: latent cut points, strongly_b | slightly_b | no_difference | slightly_a | strongly_a (the same
#: as the analysis' simulation, analysis.simulate.THRESHOLDS)
OBSERVER_THRESHOLDS: tuple[float, float, float, float] = (-2.5, -0.8, 0.8, 2.5)


@dataclass(frozen=True)
class ObserverSettings:
    """The model observer's parameters (``docs/audit.md``, "The model observer").

    noise : scale of the logistic decision noise (1 = the analysis' ordinal model; larger = a
        less reliable observer, weaker preferences).
    bias_sd : SD of each participant's position bias towards side A (latent units).
    lapse_max : each participant's lapse rate is drawn uniformly from ``[0, lapse_max]``; a lapse
        is a uniformly random answer.
    detection_std : face motion (ARKit std) at which a face is half visible.
    coupling_scale : a coupling difference of this size is one latent unit.
    jerk_weight : weight of the log step-jerk ratio on catch trials.
    weights : question -> (motion weight, coupling weight).
    """

    noise: float = 1.0
    bias_sd: float = 0.3
    lapse_max: float = 0.1
    detection_std: float = 0.01
    coupling_scale: float = 0.1
    jerk_weight: float = 1.0
    weights: Mapping[str, tuple[float, float]] = field(default_factory=lambda: dict(OBSERVER_WEIGHTS))


def read_audit(package: str | Path) -> dict[str, dict[str, Any]]:
    """``pair -> audit row`` of ``PKG/audit/audit.csv`` (numbers as float, flags as bool)."""
    path = Path(package) / "audit" / "audit.csv"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: not found; run b2f study audit {package} first")
    out: dict[str, dict[str, Any]] = {}
    with path.open(newline="") as fh:
        for row in csv.DictReader(fh):
            rec: dict[str, Any] = {}
            for k, v in row.items():
                if v in ("true", "false"):
                    rec[k] = v == "true"
                else:
                    try:
                        rec[k] = float(v) if v != "" else math.nan
                    except ValueError:
                        rec[k] = v
            for k in ("pair", "experiment", "kind", "clip", "method", "baseline", "flags"):
                rec[k] = row.get(k, "")
            out[row["pair"]] = rec
    return out


def _finite(v: Any, default: float = 0.0) -> float:
    return float(v) if isinstance(v, (int, float)) and math.isfinite(v) else default


def observer_evidence(row: Mapping[str, Any], question: str, settings: ObserverSettings) -> float:
    """The latent preference for the method side of one pair and question (before noise).

    ``motion = ln((s_m + d) / (s_b + d))`` with ``s`` the sides' face std and ``d`` the
    detection std (a Weber contrast of visible face motion); ``visible = min(v_m, v_b)`` with
    ``v = s / (s + d)``; ``coupling = visible * (c_m - c_b) / coupling_scale``; on catch pairs
    ``jerk = ln(jerk_ratio)`` (the step side's jerk gives it away). The evidence is
    ``w_motion * motion + w_coupling * coupling + jerk_weight * jerk``.
    """
    d = settings.detection_std
    s_m, s_b = _finite(row.get("face_std_method")), _finite(row.get("face_std_baseline"))
    motion = math.log((s_m + d) / (s_b + d))
    visible = min(s_m / (s_m + d), s_b / (s_b + d))
    coupling = visible * _finite(row.get("coupling_difference")) / settings.coupling_scale
    w_motion, w_coupling = settings.weights.get(question, DEFAULT_OBSERVER_WEIGHT)
    evidence = w_motion * motion + w_coupling * coupling
    ratio = _finite(row.get("jerk_ratio"), 1.0)
    if row.get("baseline") == "step" and ratio > 0:
        evidence += settings.jerk_weight * math.log(ratio)
    return evidence


def observer_answer(evidence: float, method_side: str, bias: float, lapse: float, noise: float,
                    scale: list[str], rng: random.Random) -> str:
    """One ordinal-logistic answer: latent ``x * evidence + bias + noise * logistic`` (``x`` = +1
    with the method on A) cut at :data:`OBSERVER_THRESHOLDS`; a lapse answers at random."""
    if rng.random() < lapse:
        return rng.choice(scale)
    u = min(max(rng.random(), 1e-12), 1 - 1e-12)
    x = 1.0 if method_side == "A" else -1.0
    latent = x * evidence + bias + noise * math.log(u / (1 - u))
    level = sum(latent > t for t in OBSERVER_THRESHOLDS)  # 0 = strongly_b .. 4 = strongly_a
    return ("strongly_b", "slightly_b", "no_difference", "slightly_a", "strongly_a")[level]


def observer(audit: Mapping[str, Mapping[str, Any]], stimuli: Mapping[str, Mapping[str, Any]],
             settings: ObserverSettings | None = None, *, seed: int | None = None) -> Policy:
    """A model observer (one participant): answers from the stimulus audit, not from a plant.

    Parameters
    ----------
    audit : ``pair -> audit row`` (:func:`read_audit`).
    stimuli : video file name -> manifest stimulus (``pair``, ``kind``, ``method_side``,
        optional ``expected``).
    settings : :class:`ObserverSettings`.
    seed : draws this participant's position bias and lapse rate.

    The returned policy's ``bias`` and ``lapse`` attributes hold the participant's draws.
    Instructed catches are answered as instructed (unless the participant lapses).
    """
    cfg = settings or ObserverSettings()
    draw = random.Random(seed)
    bias = draw.gauss(0.0, cfg.bias_sd) if cfg.bias_sd > 0 else 0.0
    lapse = draw.uniform(0.0, cfg.lapse_max)

    def policy(trial: dict[str, Any], question: str, scale: list[str], rng: random.Random) -> str:
        stim = stimuli[Path(str(trial["video"]).split("?")[0]).name]
        expected = stim.get("expected") or {}
        if stim.get("kind") == "instructed" and question in expected:
            return expected[question] if rng.random() >= lapse else rng.choice(scale)
        row = audit.get(stim["pair"])
        if row is None:
            raise KeyError(f"pair {stim['pair']!r} is not in the audit; rerun b2f study audit")
        evidence = observer_evidence(row, question, cfg)
        return observer_answer(evidence, stim["method_side"], bias, lapse, cfg.noise, scale, rng)

    policy.bias, policy.lapse = bias, lapse  # type: ignore[attr-defined]
    return policy
