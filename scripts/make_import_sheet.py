"""Make ``docs/img/import/contact_sheet.png``: a BVH's source skeleton as a stick figure (top row,
seen from the front of the actor) and the imported SMPL-X clip on the procedural avatar (bottom
row) at the same instants. Without ``--bvh``, a synthetic walking-and-waving CMU-style BVH.

Usage::

    PYOPENGL_PLATFORM=osmesa python scripts/make_import_sheet.py [--bvh REAL.bvh] [--start S]
        [--skeleton auto|cmu|bandai|mixamo|secondlife|MAP.toml] [--out docs/img/import/contact_sheet.png]

Any rig the importer accepts works: the sides and the hips come from the importer's joint map.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from b2f.mocap.conventions import JointMap, resolve_joint_map
from b2f.motion.skeleton import BODY_JOINT_NAMES

INSTANTS_S = (0.0, 0.5, 1.0, 1.5, 2.0, 2.5)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("docs/img/import/contact_sheet.png"))
    p.add_argument("--bvh", type=Path, default=None, help="a real BVH file (default: a synthetic CMU-style one)")
    p.add_argument("--start", type=float, default=0.0, help="seconds into the clip of the first instant")
    p.add_argument("--skeleton", default="auto", help="BVH joint names, as b2f import-motion --skeleton (default: auto)")
    args = p.parse_args(argv)

    from render.gl import configure

    configure()  # before pyrender is imported
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from b2f.mocap import import_motion_info
    from b2f.mocap.axes import UP_ROTATIONS
    from b2f.mocap.bvh_reader import read_bvh
    from b2f.mocap.source import from_bvh
    from b2f.mocap.synthetic_bvh import make_bvh
    from render.config import RenderConfig
    from render.motion import BodyMotion, SideSpec
    from render.stimulus import render_pair_frames

    with tempfile.TemporaryDirectory() as tmp:
        src = args.bvh
        if src is None:
            src = Path(tmp) / "walk_wave.bvh"
            src.write_text(make_bvh("cmu", rest="apose", fps=120, seconds=3.0).text)
        clip, info = import_motion_info(src, skeleton=args.skeleton)
        bvh = read_bvh(src)
        joint_map = resolve_joint_map(bvh.names, args.skeleton, str(src))
    source = from_bvh(bvh)
    _, spos = source.world()  # (N, J, 3) file units and axes
    up = UP_ROTATIONS[info.up]
    spos = info.units_m * spos @ up.T  # metres, y up
    instants = [args.start + t for t in INSTANTS_S]
    idx30 = np.array([round(t * 30) for t in instants])
    idx_src = np.array([round(t * bvh.fps) + info.dropped_frames for t in instants])
    sides = _joint_sides(bvh.parents, joint_map)
    facing = _facing_rotations(spos, *_hips(joint_map))  # (N, 3, 3): the actor's front towards the viewer

    body = BodyMotion.from_clip(clip).take(idx30)
    side = SideSpec(body=body, arkit=np.zeros((len(idx30), 51), np.float32))
    config = RenderConfig.for_size(320, 320)
    frames = render_pair_frames(side, side, config)  # (K, H, 2W, 3)

    k = len(INSTANTS_S)
    fig, axes = plt.subplots(2, k, figsize=(2.2 * k, 4.8), gridspec_kw={"height_ratios": [1, 1]})
    parents = bvh.parents
    for c in range(k):
        ax = axes[0, c]
        pts = spos[idx_src[c]] @ facing[idx_src[c]].T
        root = pts[0]
        for j, par in enumerate(parents):
            if par >= 0 and "root" not in bvh.names[par].lower():  # front view, as the avatar's camera (the actor's left on the right)
                ax.plot([pts[par, 0] - root[0], pts[j, 0] - root[0]], [pts[par, 1], pts[j, 1]], "-",
                        color=SIDE_COLOURS[sides[j]], lw=1.5)
        ax.set_xlim(-0.9, 0.9)
        ax.set_ylim(-0.05, 1.95)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"t = {instants[c]:.1f} s", fontsize=9)
        axes[1, c].imshow(frames[c][:, : config.width])
        axes[1, c].axis("off")
    axes[0, 0].set_ylabel("source BVH skeleton\n(front view)", fontsize=9)
    fig.text(0.01, 0.25, "imported\nSMPL-X clip", fontsize=9, rotation=90, va="center")
    what = args.bvh.name if args.bvh else "CMU-style A-pose BVH (synthetic)"
    fig.suptitle(f"b2f import-motion: {what}, {info.convention} skeleton, {bvh.fps:g} fps, "
                 f"units {info.units_m:g} m -> Motion-X 30 fps", fontsize=10)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(args.out)
    return 0


#: stick-figure colour of the actor's left, right and centre joints
SIDE_COLOURS = {"left": "tab:blue", "right": "tab:red", "": "k"}


def _joint_sides(parents: np.ndarray, joint_map: JointMap) -> list[str]:
    """Per source joint, ``"left"``, ``"right"`` or ``""``: the side of the SMPL-X joint it drives,
    else its parent's (fingers, End-Site chains); from the joint map, so any naming works."""
    driven = {int(s): n.split("_")[0] for n, s in zip(BODY_JOINT_NAMES, joint_map.source, strict=True)
              if s >= 0 and n.startswith(("left_", "right_"))}
    sides: list[str] = []
    for j, par in enumerate(parents):
        sides.append(driven.get(j, sides[par] if par >= 0 else ""))
    return sides


def _hips(joint_map: JointMap) -> tuple[int, int]:
    """The source joints driving SMPL-X's left and right hip."""
    return tuple(int(joint_map.source[BODY_JOINT_NAMES.index(f"{side}_hip")]) for side in ("left", "right"))


def _facing_rotations(pos: np.ndarray, left: int, right: int) -> np.ndarray:
    """Per frame, the rotation about +y that turns the actor's front (from the hips' left-right
    line, source joints ``left`` and ``right``) towards +z (the viewer), smoothed over 1 s."""
    lat = pos[:, left] - pos[:, right]
    kernel = np.ones(31) / 31
    lat = np.stack([np.convolve(np.pad(lat[:, i], 15, mode="edge"), kernel, "valid") for i in range(3)], 1)
    yaw = np.arctan2(-lat[:, 2], lat[:, 0])  # angle of the actor's left from +x
    c, s = np.cos(-yaw), np.sin(-yaw)
    r = np.zeros((len(yaw), 3, 3))
    r[:, 0, 0], r[:, 0, 2], r[:, 1, 1], r[:, 2, 0], r[:, 2, 2] = c, s, 1.0, -s, c
    return r


if __name__ == "__main__":
    raise SystemExit(main())
