"""Write the shipped synthetic style references ``b2f/data/styles/<persona>.npz``
(:data:`b2f.inference.style_references.STYLE_REFERENCES`): the synthetic world of seed 0 (16 clips
of 6 s), the first clip of each persona, its face only (body zero), as a compressed Motion-X
``.npz`` with its provenance in ``meta_json``.

Usage::

    python scripts/make_style_references.py [--out b2f/data/styles]
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

from b2f.inference.style_references import STYLE_REFERENCES
from b2f.motion.motionx import LAYOUT, load_clip
from b2f.synth import generate_world

WORLD_SEED, WORLD_CLIPS, WORLD_SECONDS = 0, 16, 6.0
#: the fields a style reference keeps (the rest is written as zeros)
FACE_FIELDS = ("pose_jaw", "face_expr")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("b2f/data/styles"))
    args = p.parse_args(argv)
    wanted = {ref.name: ref for ref in STYLE_REFERENCES.values() if ref.file.startswith("styles/")}
    with tempfile.TemporaryDirectory() as tmp:
        world = Path(tmp)
        generate_world(world, n_clips=WORLD_CLIPS, seed=WORLD_SEED, duration_s=WORLD_SECONDS, progress=False)
        first: dict[str, tuple[Path, dict]] = {}  # persona -> its first clip (relative path), meta
        for meta_path in sorted((world / "meta").rglob("*.json")):
            meta = json.loads(meta_path.read_text())
            rel = meta_path.relative_to(world / "meta").with_suffix(".npy")
            first.setdefault(meta["persona"]["name"], (rel, meta))
        missing = sorted(set(wanted) - set(first))
        if missing:
            raise SystemExit(f"no clip of persona(s) {', '.join(missing)} in the world; raise WORLD_CLIPS")
        for name, ref in wanted.items():
            rel, meta = first[name]
            clip = load_clip(world / "motion_data" / "smplx_322" / rel)
            fields = {n: (getattr(clip, n) if n in FACE_FIELDS else np.zeros((clip.n_frames, w))).astype(np.float32)
                      for n, w in LAYOUT}
            provenance = {"world_seed": WORLD_SEED, "world_clips": WORLD_CLIPS, "duration_s": WORLD_SECONDS,
                          "clip": str(rel.with_suffix("")), "persona": meta["persona"]}
            out = args.out / Path(ref.file).name
            out.parent.mkdir(parents=True, exist_ok=True)
            np.savez_compressed(out, **fields, meta_json=np.array(json.dumps(provenance)))
            print(f"{out}: {name} from {rel} ({clip.n_frames} frames)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
