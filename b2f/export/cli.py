"""``b2f export-faces FACE.npz --out-dir DIR``: a generated face as ARKit CSV/JSON/NPZ, Motion-X .npy, BVH."""

from __future__ import annotations

import argparse
from pathlib import Path

from b2f.export.faces import DEFAULT_FORMATS, FORMATS, export_face


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="b2f export-faces", description="Export a generated face (ARKit CSV/JSON/NPZ, Motion-X .npy, BVH).")
    p.add_argument("face", type=Path, help="generated face .npz (expression, jaw, fps, meta_json)")
    p.add_argument("--out-dir", type=Path, required=True)
    p.add_argument("--formats", default=",".join(DEFAULT_FORMATS), help=f"comma-separated, from {','.join(FORMATS)} (default: %(default)s)")
    p.add_argument("--body", type=Path, default=None, help="the body clip (for motionx and bvh): Motion-X .npy/.npz, .bvh or AMASS .npz")
    p.add_argument("--converter", type=Path, default=None, help="FLAME->ARKit checkpoint (default: the embedded one)")
    p.add_argument("--rig", action="append", default=[], help="also write shape-key values for a rig map (name or CSV path); repeatable")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    formats = tuple(f.strip() for f in args.formats.split(",") if f.strip())
    written = export_face(args.face, args.out_dir, formats, args.body, args.converter, tuple(args.rig), args.force)
    for name, path in written.items():
        print(f"{name}: {path}")
    return 0
