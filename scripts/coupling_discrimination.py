"""How well the audit's body-face coupling tells a face made for its body from a deranged one.

For fresh synthetic worlds, the shipped model generates every clip's face (one style reference);
each body is then scored with its own face and with the face of another clip (a derangement), on
excerpts of several lengths. Printed per definition and length: the share of bodies whose own
face scores higher ("wins") and d' (mean / std of the paired difference). The figures behind
*Choosing the coupling measure* in ``docs/audit.md``::

    .venv/bin/python scripts/coupling_discrimination.py --seeds 61 62 --clips 40
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from contracts.face import FPS
from study.audit import coupling as cp
from study.audit import motion


def two_sided(body: dict, face: dict, max_lag_s: float = cp.MAX_LAG_S) -> float:
    """The first definition: strongest |r| at lags of either sign within ±max_lag_s."""
    n = min(len(next(iter(body.values()))), len(next(iter(face.values()))))
    fb, ff = cp._matrix(body, n), cp._matrix(face, n)
    ff = ff[ff.std(axis=1) > cp.STILL_STD]
    if not len(ff):
        return 0.0
    lag = int(round(max_lag_s * FPS))
    fwd = np.abs(cp.correlation_by_lag(fb, ff, lag))        # face after body
    back = np.abs(cp.correlation_by_lag(ff, fb, lag))       # body after face: (L+1, Kf, Kb)
    best = np.maximum(fwd.max(axis=0), back.max(axis=0).T)  # (Kb, Kf)
    return float(best.max(axis=0).mean())


DEFINITIONS = {"causal signed (audit)": cp.coupling, "two-sided |r| (first)": two_sided}


def world_faces(root: Path, n: int, seed: int) -> list[tuple[motion.Kinematics, np.ndarray]]:
    """``[(body kinematics, model ARKit face (T, 51))]`` of a fresh world's clips."""
    from b2f.arkit.converter import ArkitConverter
    from b2f.inference.face_generator import FaceGenerator
    from b2f.motion.features import face_features
    from b2f.motion.motionx import load_clip
    from b2f.synth import generate_world

    generate_world(root, n_clips=n, seed=seed, duration_s=10.0, progress=False)
    paths = sorted((root / "motion_data" / "smplx_322").rglob("*.npy"))
    gen, conv = FaceGenerator.from_checkpoint(None), ArkitConverter.from_checkpoint(None)
    style = face_features(load_clip(paths[0]))
    out = []
    for p in paths:
        c = load_clip(p)
        kin = motion.kinematics(c.root_orient, c.pose_body.reshape(-1, 21, 3), c.trans)
        out.append((kin, conv.convert(gen.generate(gen.body_input(c), style))))
    return out


def excerpt(kin: motion.Kinematics, face: np.ndarray, seconds: float) -> tuple[dict, dict]:
    sl = slice(int(0.5 * FPS), int((0.5 + seconds) * FPS))
    k = motion.Kinematics(kin.positions[sl], kin.rotations[sl], kin.names)
    return motion.body_signals(k), motion.face_signals(face[sl])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[61, 62])
    p.add_argument("--clips", type=int, default=40)
    p.add_argument("--seconds", type=float, nargs="+", default=[3, 4, 6, 9])
    p.add_argument("--shift", type=int, default=7, help="derangement: clip i gets clip i+shift's face")
    a = p.parse_args(argv)
    print("| world | excerpt | " + " | ".join(f"{d}: wins, d'" for d in DEFINITIONS) + " |")
    print("|---|---|" + "---|" * len(DEFINITIONS))
    for seed in a.seeds:
        with tempfile.TemporaryDirectory() as tmp:
            clips = world_faces(Path(tmp), a.clips, seed)
        for secs in a.seconds:
            cells = []
            for fn in DEFINITIONS.values():
                diff = []
                for i, (kin, face) in enumerate(clips):
                    other = clips[(i + a.shift) % len(clips)][1]
                    body, own = excerpt(kin, face, secs)
                    _, foreign = excerpt(kin, other, secs)
                    diff.append(fn(body, own) - fn(body, foreign))
                d = np.asarray(diff)
                cells.append(f"{np.mean(d > 0):.2f}, {d.mean() / d.std():.2f}")
            print(f"| seed {seed} | {secs:g} s | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
