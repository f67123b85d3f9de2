"""``b2f character SUBCOMMAND``: check a character file, pose it with a body clip."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from contracts.arkit import ARKIT_DIM, LIVE_LINK_DIM
from contracts.commands import CommandTable, usage_lines
from contracts.files import atomic_open, atomic_write_text
from render.character.check import preview_sheet, report
from render.character.pose import pose_arrays
from render.character.rig import load_rig
from render.gl import configure

#: subcommand -> (entry, one-line help), entries as in :mod:`contracts.commands`
SUBCOMMANDS: CommandTable = {
    "check": ("render.character.cli:check_main", "joints mapped, ARKit names found/missing, height, preview sheet"),
    "pose": ("render.character.cli:pose_main", "the character's posed joint positions for a body clip (.npz)"),
}


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in {"-h", "--help"}:
        print("\n".join(["usage: b2f character SUBCOMMAND [ARGS...]", "", "subcommands:", *usage_lines(SUBCOMMANDS)]))
        return 0 if args else 2
    print(f"b2f character: error: unknown subcommand {args[0]!r}", file=sys.stderr)
    return 2


def _check_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="b2f character check", description="Check a glTF / GLB / VRM character for the toolkit.")
    p.add_argument("character", type=Path, help="character file (.glb, .gltf, .vrm)")
    p.add_argument("--mapping", type=Path, default=None, help="mapping TOML (default: <character>.mapping.toml if present)")
    p.add_argument("--json", type=Path, default=None, help="write the report as JSON here")
    p.add_argument("--preview", type=Path, default=None, help="write a preview sheet PNG here")
    return p


def check_main(argv: Sequence[str] | None = None) -> int:
    """``b2f character check CHAR [--json OUT] [--preview PNG] [--mapping MAP.toml]``: print (and
    write as JSON) the joints mapped, the ARKit names found and missing, the height, the counts."""
    args = _check_parser().parse_args(argv)
    rig = load_rig(args.character, args.mapping)
    rep = report(rig)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(args.json, json.dumps(rep, indent=2) + "\n")
    print(f"{rep['file']}: {rep['format']}, {rep['vertices']} vertices, {rep['triangles']} triangles, "
          f"{rep['joints']} joints, {rep['morphs']} morphs, height {rep['height_m']:.3f} m")
    print(f"skeleton ({rep['skeleton_convention']}): {len(rep['joints_mapped'])}/22 SMPL-X body joints mapped"
          + (f"; eyes {rep['eyes']['left']}, {rep['eyes']['right']}" if len(rep["eyes"]) == 2 else "; no eye joints"))
    for smplx_name, joint in rep["joints_mapped"].items():
        print(f"  {smplx_name:<15} -> {joint}")
    print(f"ARKit: {len(rep['arkit_found'])} of {LIVE_LINK_DIM} found" + (f"; missing ({len(rep['arkit_missing'])}): "
          f"{', '.join(rep['arkit_missing'])}" if rep["arkit_missing"] else ""))
    if len(rep["arkit_missing"]) == ARKIT_DIM:
        print("  no ARKit blendshapes: the body renders, the face stays neutral")
    if args.preview is not None:
        configure()
        preview_sheet(rig, args.preview)
        print(f"preview sheet: {args.preview}")
    return 0


def _pose_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="b2f character pose", description="Posed joint positions of a character driven by a body clip.")
    p.add_argument("character", type=Path, help="character file (.glb, .gltf, .vrm)")
    p.add_argument("--body", type=Path, required=True, help="body clip: Motion-X .npy / .npz, .bvh or AMASS .npz")
    p.add_argument("--out", type=Path, required=True, help="output .npz")
    p.add_argument("--mapping", type=Path, default=None, help="mapping TOML (default: <character>.mapping.toml if present)")
    p.add_argument("--max-frames", type=int, default=None, help="pose at most this many frames")
    return p


def pose_main(argv: Sequence[str] | None = None) -> int:
    """``b2f character pose CHAR --body CLIP --out POSE.npz``: the character's posed joints per
    frame, one ``(T, 3)`` array per mapped SMPL-X body joint (:func:`render.character.pose.pose_arrays`)."""
    args = _pose_parser().parse_args(argv)
    if args.out.suffix != ".npz":
        raise ValueError(f"{args.out}: the output must be a .npz file")
    arrays = pose_arrays(args.character, args.body, args.mapping, args.max_frames)
    with atomic_open(args.out) as fh:
        np.savez(fh, **arrays)
    meta = json.loads(str(arrays["meta_json"]))
    print(f"{args.out}: {meta['frames']} frames, {len(arrays) - 2} joints (SMPL-X names), root scale {meta['root_scale']:.3f}")
    return 0
