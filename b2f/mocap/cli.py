"""``b2f import-motion SRC --out CLIP.npy``: a BVH or AMASS file -> a Motion-X clip."""

from __future__ import annotations

import argparse
from pathlib import Path

from b2f.mocap.axes import UNITS
from b2f.mocap.conventions import CONVENTIONS
from b2f.mocap.importer import import_motion_info, write_motion_clip
from b2f.motion.captured_face import capture_path
from b2f.motion.motionx import FPS

SKELETON_CHOICES = ("auto",) + tuple(c for c in CONVENTIONS if c != "smplx")


def _skeleton(value: str) -> str:
    if value in SKELETON_CHOICES or value == "smplx" or value.lower().endswith(".toml"):
        return value
    raise argparse.ArgumentTypeError(f"use {'|'.join(SKELETON_CHOICES)} or a MAP.toml, got {value!r}")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="b2f import-motion",
        description="Import a BVH or AMASS .npz as a Motion-X (T, 322) clip at 30 fps, retargeted to SMPL-X.",
    )
    p.add_argument("src", type=Path, help="motion file: .bvh or AMASS .npz")
    p.add_argument("--out", type=Path, required=True, help="output clip (.npy (T, 322); written atomically)")
    p.add_argument("--skeleton", type=_skeleton, default="auto",
                   help=f"BVH joint names: {'|'.join(SKELETON_CHOICES)} or MAP.toml (default: auto)")
    p.add_argument("--fps", type=float, default=FPS, help="output frame rate (default: %(default)g)")
    p.add_argument("--units", choices=("auto", *UNITS), default="auto", help="BVH units (default: auto; cgspeed = CMU's 1/0.45 inch)")
    p.add_argument("--up", choices=("auto", "y", "z"), default="auto", help="up axis of the source (default: auto)")
    p.add_argument("--start", type=float, default=None, metavar="S", help="first second of the source to keep")
    p.add_argument("--end", type=float, default=None, metavar="S", help="last second of the source to keep")
    p.add_argument("--keep-first-frame", action="store_true",
                   help="keep a BVH's leading calibration T-/A-pose (or all-zero rest) frame(s), which are dropped by default")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.out.suffix.lower() not in (".npy", ".npz"):
        raise ValueError(f"{args.out}: --out must be a .npy (or .npz) clip file")
    if args.fps <= 0:
        raise ValueError(f"--fps must be positive, got {args.fps:g}")
    clip, info = import_motion_info(args.src, args.skeleton, args.fps, args.units, args.up, args.start, args.end,
                                    drop_rest_frame=not args.keep_first_frame)
    out = write_motion_clip(clip, args.out)
    dropped = (f", {info.dropped_frames} leading calibration frame(s) dropped (--keep-first-frame keeps them)"
               if info.dropped_rest_frame else "")
    face = f"; captured face ({info.face}) kept, all of it in {capture_path(out)}" if clip.capture is not None else ""
    print(f"{out}: {clip.n_frames} frames at {args.fps:g} fps from {info.kind} ({info.convention}){dropped}{face}")
    return 0
