"""What the stimulus audit reads (``b2f study audit``, ``docs/audit.md``): ``DIR/faces/sides.json``
and ``DIR/faces/bodies/*.npz``, so the audit needs the package alone."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from contracts.face import FPS
from contracts.files import atomic_write_text
from study.stimuli.faces import Faces, save_npz_atomic
from study.stimuli.inputs import BuildInputs
from study.stimuli.stimulus_jobs import SidePlan, StimulusJob


def write_audit_inputs(jobs: list[StimulusJob], inputs: BuildInputs, faces: Faces, out_dir: Path) -> Path:
    """What each side of each pair shows (its body clip, trimmed, and its face file). Bodies are
    ``root_orient (T, 3)``, ``body_pose (T, 21, 3)``, ``trans (T, 3)`` float32."""
    bodies: dict[str, str] = {}
    for cid in sorted({s.clip for job in jobs for s in (job.side_a, job.side_b)}):
        clip = inputs.clips[cid]
        rel = f"bodies/{clip.key[:24]}.npz"
        path = out_dir / "faces" / rel
        if not path.is_file():
            save_npz_atomic(path, root_orient=clip.root_orient, body_pose=clip.body_pose, trans=clip.trans,
                            fps=np.int64(FPS), clip=np.str_(cid))
        bodies[cid] = rel
    pairs: dict[str, Any] = {}
    for job in jobs:
        if job.kind == "practice" or job.pair in pairs:
            continue
        method, baseline = (job.side_a, job.side_b) if job.method_side == "A" else (job.side_b, job.side_a)
        pairs[job.pair] = {"method": _side_record(method, inputs, faces, bodies),
                           "baseline": _side_record(baseline, inputs, faces, bodies)}
    path = out_dir / "faces" / "sides.json"
    atomic_write_text(path, json.dumps({"format": 1, "pairs": pairs}, indent=1, sort_keys=True))
    return path


def _side_record(side: SidePlan, inputs: BuildInputs, faces: Faces, bodies: dict[str, str]) -> dict[str, Any]:
    clip = inputs.clips[side.clip]
    face = None if side.face_clip is None else f"{faces.arkit(side.face_clip, side.style, side.system)[0]}.npz"
    return {"condition": side.condition, "body": bodies[side.clip], "face": face,
            "face_clip": side.face_clip, "frames": clip.n_frames,
            "step_hold": inputs.config.catch.hold_frames if side.condition == "step" else 0}
