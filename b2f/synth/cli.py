"""``b2f synth``: write a synthetic Motion-X-format dataset."""

from __future__ import annotations

import argparse
from pathlib import Path

from b2f.synth.world import generate_world


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="b2f synth", description=__doc__)
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--clips", type=int, default=500, help="number of clips (default 500)")
    p.add_argument("--seed", type=int, default=0, help="world seed (default 0)")
    p.add_argument("--duration", type=float, default=10.0, help="seconds per clip (default 10)")
    p.add_argument(
        "--arkit-map",
        type=Path,
        default=None,
        help="ARKit->FLAME matrix (51, 103) in EMAGE mat_final.npy format (default: built-in)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace an existing world in --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    s = generate_world(args.out, args.clips, args.seed, duration_s=args.duration,
                       arkit_map_path=args.arkit_map, overwrite=args.overwrite,
                       progress=not args.no_progress)  # fmt: skip
    print(f"wrote {s.n_clips} clips to {s.out_dir} ({s.seconds:.1f} s); Motion-X clips under "
          f"{s.out_dir / 'motion_data' / 'smplx_322'}")  # fmt: skip
    return 0
