"""Make ``docs/img/import/contact_sheet.png``: a synthetic walking-and-waving CMU-style BVH, its
source skeleton as a stick figure (top row) and the imported SMPL-X clip on the procedural avatar
(bottom row) at the same instants.

Usage::

    PYOPENGL_PLATFORM=osmesa python scripts/make_import_sheet.py [--out docs/img/import/contact_sheet.png]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

INSTANTS_S = (0.0, 0.5, 1.0, 1.5, 2.0, 2.5)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("docs/img/import/contact_sheet.png"))
    args = p.parse_args(argv)

    from render.gl import configure

    configure()  # before pyrender is imported
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from b2f.mocap import import_motion
    from b2f.mocap.bvh_reader import read_bvh
    from b2f.mocap.source import from_bvh
    from b2f.mocap.synthetic import make_bvh
    from render.config import RenderConfig
    from render.motion import BodyMotion, SideSpec
    from render.stimulus import render_pair_frames

    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "walk_wave.bvh"
        src.write_text(make_bvh("cmu", rest="apose", fps=120, seconds=3.0).text)
        clip = import_motion(src)
        bvh = read_bvh(src)
    source = from_bvh(bvh)
    _, spos = source.world()  # (N, J, 3) cm, y up
    spos = spos / 100.0
    idx30 = np.array([round(t * 30) for t in INSTANTS_S])
    idx_src = np.array([round(t * bvh.fps) for t in INSTANTS_S])

    body = BodyMotion.from_clip(clip).take(idx30)
    side = SideSpec(body=body, arkit=np.zeros((len(idx30), 51), np.float32))
    config = RenderConfig.for_size(320, 320)
    frames = render_pair_frames(side, side, config)  # (K, H, 2W, 3)

    k = len(INSTANTS_S)
    fig, axes = plt.subplots(2, k, figsize=(2.2 * k, 4.8), gridspec_kw={"height_ratios": [1, 1]})
    parents = bvh.parents
    for c in range(k):
        ax = axes[0, c]
        pts = spos[idx_src[c]]
        root = pts[0]
        for j, par in enumerate(parents):
            if par >= 0:  # front view, as the avatar's camera (the actor's left on the right)
                ax.plot([pts[par, 0] - root[0], pts[j, 0] - root[0]], [pts[par, 1], pts[j, 1]], "-",
                        color="tab:blue" if "Left" in bvh.names[j] else "tab:red" if "Right" in bvh.names[j] else "k", lw=1.5)
        ax.set_xlim(-0.9, 0.9)
        ax.set_ylim(-0.05, 1.95)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"t = {INSTANTS_S[c]:.1f} s", fontsize=9)
        axes[1, c].imshow(frames[c][:, : config.width])
        axes[1, c].axis("off")
    axes[0, 0].set_ylabel("source BVH skeleton\n(front view)", fontsize=9)
    fig.text(0.01, 0.25, "imported\nSMPL-X clip", fontsize=9, rotation=90, va="center")
    fig.suptitle("b2f import-motion: CMU-style A-pose BVH, 120 fps, cm -> Motion-X 30 fps", fontsize=10)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
