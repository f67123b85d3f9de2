"""``b2f synth``: write a synthetic Motion-X-format dataset, procedural (``--clips``) or from
captured bodies (``--bodies DIR``: faces from the same rules, split by content and style)."""

from __future__ import annotations

import argparse
from pathlib import Path

from b2f.synth.augment import parse_augment
from b2f.synth.bodies import DEFAULT_LABEL_PATTERN, generate_body_world, parse_cells
from b2f.synth.world import generate_world


def _names(text: str) -> tuple[str, ...]:
    return tuple(x.strip() for x in text.split(",") if x.strip())


def _augment(text: str) -> tuple[str, ...]:
    try:
        return parse_augment(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--augment: ")) from None


def _cells(text: str) -> tuple[tuple[str, str], ...]:
    try:
        return parse_cells(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--holdout-cells: ")) from None


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="b2f synth", description=__doc__)
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--clips", type=int, default=500, help="number of procedural clips (default 500)")
    p.add_argument("--seed", type=int, default=0, help="world seed (default 0)")
    p.add_argument("--duration", type=float, default=10.0, help="seconds per procedural clip (default 10)")
    p.add_argument(
        "--arkit-map",
        type=Path,
        default=None,
        help="ARKit->FLAME matrix (51, 103) in EMAGE mat_final.npy format (default: built-in)",
    )
    b = p.add_argument_group("real-body world (--bodies): OUT/train and OUT/heldout")
    b.add_argument("--bodies", type=Path, help="folder of captured bodies (.bvh, AMASS .npz, Motion-X .npy)")
    b.add_argument("--personas", type=Path, help="TOML with a [personas] table: style label -> persona "
                   "(default: the Bandai Namco style map)")
    b.add_argument("--label-pattern", default=DEFAULT_LABEL_PATTERN,
                   help="regex with (?P<content>) and (?P<style>) groups matched against file stems")
    b.add_argument("--holdout-content", type=_names, default=(), metavar="A,B",
                   help="content labels held out (written to OUT/heldout)")
    b.add_argument("--holdout-style", type=_names, default=(), metavar="A,B",
                   help="style labels held out (written to OUT/heldout)")
    b.add_argument("--holdout-cells", type=_cells, default=(), metavar="CONTENT:STYLE,...",
                   help="whole content x style cells held out (every take of that content in that style)")
    b.add_argument("--holdout-takes", type=float, default=0.0, metavar="FRACTION",
                   help="also hold out this fraction of the takes of every other cell (seeded by --seed)")
    b.add_argument("--augment", type=_augment, default=(), metavar="mirror,speed",
                   help="also write, for every training clip (never a held-out one), a left/right "
                   "mirrored copy (mirror) and copies played at 0.8x and 1.25x speed (speed), "
                   "each with its face from its own body")
    p.add_argument("--overwrite", action="store_true", help="replace an existing world in --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.bodies is not None:
        s = generate_body_world(args.bodies, args.out, args.seed, args.personas, args.label_pattern,
                                args.holdout_content, args.holdout_style, args.arkit_map, args.overwrite,
                                progress=not args.no_progress, augment=args.augment,
                                holdout_cells=args.holdout_cells, holdout_takes=args.holdout_takes)  # fmt: skip
        print(f"wrote {len(s.train)} training clips to {args.out / 'train'} and {len(s.heldout)} held-out clips "
              f"to {args.out / 'heldout'} ({s.seconds:.1f} s; {len(s.skipped)} files skipped)")
        return 0
    s = generate_world(args.out, args.clips, args.seed, duration_s=args.duration,
                       arkit_map_path=args.arkit_map, overwrite=args.overwrite,
                       progress=not args.no_progress)  # fmt: skip
    print(f"wrote {s.n_clips} clips to {s.out_dir} ({s.seconds:.1f} s); Motion-X clips under "
          f"{s.out_dir / 'motion_data' / 'smplx_322'}")  # fmt: skip
    return 0
