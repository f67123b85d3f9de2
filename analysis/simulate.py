"""Simulate response sets in the schema with known effects (tests, power, demos).

Generative model per main answer of participant *p* on clip *c* and question *q*: a latent
"favours the method" value ``effect[q] + u_p + v_c + e`` with ``u_p ~ N(0, sd_participant)``,
``v_c ~ N(0, sd_clip)`` and ``e`` standard logistic; ``position_bias`` is added on the A/B scale
(towards side A). The latent A/B value is cut at ``thresholds`` into the five answers, so with
``sd_participant = sd_clip = 0`` the data follow exactly the cumulative-logit model of
:mod:`analysis.ordinal` with ``beta = effect[q]``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace

import numpy as np
import pandas as pd

from analysis.schema import RESPONSES
from contracts.responses import COLUMNS, PAPER_QUESTIONS

#: default cut points of the latent A/B value (strongly_b | slightly_b | nd | slightly_a | strongly_a)
THRESHOLDS: tuple[float, float, float, float] = (-2.5, -0.8, 0.8, 2.5)


@dataclass
class SimulationConfig:
    """What to simulate; every field has a default that gives a small valid data set."""

    n_participants: int = 30
    n_trials: int = 8
    n_catch: int = 2
    experiments: Sequence[str] = ("static",)
    questions: Sequence[str] = PAPER_QUESTIONS
    #: latent effect (log cumulative odds towards the method) per question; missing = 0
    effects: Mapping[str, float] = field(default_factory=dict)
    sd_participant: float = 0.0
    sd_clip: float = 0.0
    position_bias: float = 0.0
    thresholds: Sequence[float] = THRESHOLDS
    #: fraction of participants who fail the catch trial (step side chosen "strongly")
    p_catch_fail: float = 0.0
    #: fraction of participants who did not complete (their last trials are missing)
    p_incomplete: float = 0.0
    platform: str = "prolific"
    seed: int = 0


def _cut(latent: np.ndarray, thresholds: Sequence[float]) -> np.ndarray:
    """Latent A/B values -> indices into RESPONSES (0 = strongly_a)."""
    level = np.digitize(latent, np.asarray(thresholds))  # 0 = strongly_b .. 4 = strongly_a
    return 4 - level


def simulate_responses(config: SimulationConfig | None = None, **overrides) -> pd.DataFrame:
    """Simulate a response table in the schema.

    Parameters
    ----------
    config : a :class:`SimulationConfig`; keyword ``overrides`` replace its fields.

    Returns
    -------
    DataFrame with :data:`analysis.schema.COLUMNS` (typed like a validated table: ints, bools,
    ISO strings for ``answered_at``), participants ``p0001...`` per experiment, sides balanced
    within participant (half the main trials with the method on A, in random order).
    """
    unknown = sorted(set(overrides) - {f.name for f in fields(SimulationConfig)})
    if unknown:
        raise ValueError(f"unknown simulation setting(s): {', '.join(unknown)}")
    cfg = replace(config or SimulationConfig(), **overrides)
    rng = np.random.default_rng(cfg.seed)
    clips = [f"clip_{i:02d}" for i in range(cfg.n_trials)]
    clip_effect = dict(zip(clips, rng.normal(0, cfg.sd_clip, len(clips)), strict=True))
    start = pd.Timestamp("2026-01-01T00:00:00Z")
    records: list[dict] = []
    serial = 0
    for experiment in cfg.experiments:
        for _ in range(cfg.n_participants):
            serial += 1
            records += _participant_records(cfg, rng, experiment, serial, clips, clip_effect, start)
    return pd.DataFrame(records, columns=list(COLUMNS))


def _participant_records(cfg: SimulationConfig, rng: np.random.Generator, experiment: str, serial: int,
                         clips: list[str], clip_effect: dict[str, float], start: pd.Timestamp) -> list[dict]:
    """The answers of participant ``serial`` of ``experiment`` (draws from ``rng`` in a fixed order)."""
    records: list[dict] = []
    pid = f"p{serial:04d}"
    u = rng.normal(0, cfg.sd_participant)
    incomplete = rng.random() < cfg.p_incomplete
    fails_catch = rng.random() < cfg.p_catch_fail
    kinds = ["main"] * cfg.n_trials + ["catch"] * cfg.n_catch
    order = rng.permutation(len(kinds))
    sides_main = np.array(["A", "B"] * (cfg.n_trials // 2) + ["A"] * (cfg.n_trials % 2))
    rng.shuffle(sides_main)
    n_done = len(kinds) - 1 - int(rng.integers(0, len(kinds) // 2)) if incomplete else len(kinds)
    t = start + pd.Timedelta(minutes=10 * serial)
    for position, item in enumerate(order[:n_done], start=1):
        kind = kinds[item]
        if kind == "main":
            clip, side = clips[item], str(sides_main[item])
            baseline, exp_name = experiment, experiment
        else:
            clip, side = f"catch_{item - cfg.n_trials}", str(rng.choice(["A", "B"]))
            baseline, exp_name = "step", experiment
        x = 1.0 if side == "A" else -1.0
        rt = float(rng.gamma(4.0, 1000.0))
        for question in cfg.questions:
            if kind == "main":
                latent = (x * (cfg.effects.get(question, 0.0) + u + clip_effect[clip])
                          + cfg.position_bias + rng.logistic())
                response = RESPONSES[_cut(np.array([latent]), cfg.thresholds)[0]]
            else:
                score = -2 if fails_catch else 2  # +2 = strongly the animated side
                a_score = score * x
                response = {2: "strongly_a", -2: "strongly_b"}[int(a_score)]
            t = t + pd.Timedelta(milliseconds=rt / len(cfg.questions))
            records.append({
                "study": "sim", "experiment": exp_name, "participant": pid,
                "platform": cfg.platform, "worker_hash": f"w{serial:04d}",
                "trial": position, "kind": kind, "stimulus": f"{exp_name}:{clip}:{side}",
                "clip": clip, "method_side": side, "baseline": baseline,
                "question": question, "response": response, "rt_ms": round(rt, 1),
                "plays": 1, "completed": not incomplete,
                "answered_at": t.isoformat(),
            })
    return records


def build_responses(rows: Sequence[Mapping], **defaults) -> pd.DataFrame:
    """A response table from a few hand-written rows, filling the columns they leave out.

    Parameters
    ----------
    rows : dicts with at least ``participant``, ``trial``, ``question``, ``response`` and
        ``method_side``; any other column of :data:`analysis.schema.COLUMNS` may be given.
    defaults : values for columns missing from a row (override the built-in defaults below).

    Built-in defaults: ``study="test"``, ``experiment="static"``, ``platform="local"``,
    ``worker_hash="w-<participant>"``, ``kind="main"``, ``clip="clip_1"``, ``baseline`` =
    ``"step"`` for catch trials else the experiment, ``stimulus="<experiment>:<clip>:<side>"``,
    ``rt_ms=1000``, ``plays=1``, ``completed=True``, ``answered_at`` one second per row from
    2026-01-01T00:00:00Z.
    """
    start = pd.Timestamp("2026-01-01T00:00:00Z")
    out = []
    for i, row in enumerate(rows):
        r = {"study": "test", "experiment": "static", "platform": "local", "kind": "main",
             "clip": "clip_1", "rt_ms": 1000.0, "plays": 1, "completed": True,
             "answered_at": (start + pd.Timedelta(seconds=i)).isoformat()}
        r.update(defaults)
        r.update(row)
        r.setdefault("worker_hash", f"w-{r['participant']}")
        r.setdefault("baseline", "step" if r["kind"] == "catch" else r["experiment"])
        r.setdefault("stimulus", f"{r['experiment']}:{r['clip']}:{r['method_side']}")
        out.append(r)
    extra = [c for c in dict.fromkeys(k for r in out for k in r) if c not in COLUMNS]
    return pd.DataFrame(out, columns=list(COLUMNS) + extra)
