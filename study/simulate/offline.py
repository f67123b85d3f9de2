"""Model observers taking a study offline: the package's trial plan for each observer (the one
the server draws, ``study.manifest.plan``), every answer from the stimulus audit
(``study.simulate.observer``), no server and no HTTP.

``b2f study predict`` (``toolkit.predict``) turns these rows into the analysis' response schema.
"""

from __future__ import annotations

import random
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from study.manifest.model import Manifest
from study.manifest.plan import make_plan, participant_seed
from study.manifest.reader import load_manifest
from study.simulate.observer import ObserverSettings, observer, read_audit


def stimulus_index(manifest: Manifest) -> dict[str, dict[str, Any]]:
    """Video file name -> what the observer needs of its stimulus (pair, kind, method side, expected)."""
    return {Path(s.file).name: {"pair": s.pair, "kind": s.kind, "method_side": s.method_side,
                                "expected": s.expected} for s in manifest.stimuli}


def observer_id(experiment: str, i: int) -> str:
    """The participant id of model observer ``i`` (0-based) of ``experiment``."""
    return f"obs-{experiment}-{i:04d}"


def observer_rows(package: str | Path, participants: int, *, seed: int = 0,
                  settings: ObserverSettings | None = None,
                  experiments: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """One row per answer of ``participants`` model observers per experiment (all, or
    ``experiments``): the response schema's columns the plan and the answer give."""
    manifest = load_manifest(package)
    study = manifest.study
    audit = read_audit(package)
    stimuli = stimulus_index(manifest)
    files = {s.id: s.file for s in manifest.stimuli}
    scale = [s.value for s in study.scale]
    questions = [q.id for q in study.questions]
    cfg = settings or ObserverSettings()
    rows = []
    for e_index, exp in enumerate(manifest.experiments):
        if experiments is not None and exp.name not in experiments:
            continue
        for i in range(participants):
            pid = observer_id(exp.name, i)
            policy = observer(audit, stimuli, cfg, seed=seed * 1_000_003 + e_index * 10_007 + i)
            rng = random.Random(f"{seed}:{pid}")
            plan = make_plan(study.presentation, exp, manifest.stimuli,
                             participant_seed(study.presentation.seed, pid))
            for trial in plan:
                for q in questions:
                    rows.append({"study": study.id, "experiment": exp.name, "participant": pid,
                                 "platform": "local", "trial": trial.position, "kind": trial.kind,
                                 "stimulus": trial.stimulus, "clip": trial.clip,
                                 "method_side": trial.method_side, "baseline": trial.baseline,
                                 "question": q, "response": policy({"video": files[trial.stimulus]}, q, scale, rng)})
    return rows
