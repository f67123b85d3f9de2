"""``b2f import-official SRC --out CKPT``: convert the authors' B2F weights to a checkpoint."""

from __future__ import annotations

import argparse
from pathlib import Path

from b2f.official.weights import import_official


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="b2f import-official", description=__doc__.split("\n")[0])
    parser.add_argument("src", type=Path, help="the authors' model_ours.pth (state dict or module pickle)")
    parser.add_argument("--out", type=Path, required=True, help="checkpoint to write")
    parser.add_argument("--force", action="store_true", help="overwrite --out")
    args = parser.parse_args(argv)
    if args.out.exists() and not args.force:
        raise FileExistsError(f"{args.out}: exists (use --force)")
    path = import_official(args.src, args.out)
    print(f"wrote {path}")
    return 0
