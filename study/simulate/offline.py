"""Model observers taking a study offline: the server's own trial plan for each observer, every
answer from the stimulus audit (``study.simulate.observer``), no server and no HTTP.

``b2f study predict`` (``toolkit.predict``) turns these rows into the analysis' response schema.
"""

from __future__ import annotations

import random
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from study.server.plan import make_plan, participant_seed
from study.server.served_study import Package, load_package
from study.simulate.observer import ObserverSettings, observer, read_audit


def stimulus_index(pkg: Package) -> dict[str, dict[str, Any]]:
    """Video file name -> what the observer needs of its stimulus (pair, kind, method side, expected)."""
    return {Path(s.file).name: {"pair": s.pair, "kind": s.kind, "method_side": s.method_side,
                                "expected": getattr(s, "expected", None)} for s in pkg.stimuli.values()}


def observer_rows(package: str | Path, participants: int, *, seed: int = 0,
                  settings: ObserverSettings | None = None,
                  experiments: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """One row per answer of ``participants`` model observers per experiment (all, or
    ``experiments``): the response schema's columns the plan and the answer give."""
    pkg = load_package(package)
    audit = read_audit(package)
    stimuli = stimulus_index(pkg)
    files = {s.id: s.file for s in pkg.stimuli.values()}
    scale = list(pkg.scale_values)
    cfg = settings or ObserverSettings()
    rows = []
    for e_index, exp in enumerate(pkg.experiments):
        if experiments is not None and exp.name not in experiments:
            continue
        for i in range(participants):
            pid = f"obs-{exp.name}-{i:04d}"
            policy = observer(audit, stimuli, cfg, seed=seed * 1_000_003 + e_index * 10_007 + i)
            rng = random.Random(f"{seed}:{pid}")
            for trial in make_plan(pkg, exp.name, participant_seed(pkg.presentation.seed, pid)):
                for q in pkg.question_ids:
                    rows.append({"study": pkg.study_id, "experiment": exp.name, "participant": pid,
                                 "platform": "local", "trial": trial.position, "kind": trial.kind,
                                 "stimulus": trial.stimulus, "clip": trial.clip,
                                 "method_side": trial.method_side, "baseline": trial.baseline,
                                 "question": q, "response": policy({"video": files[trial.stimulus]}, q, scale, rng)})
    return rows
