"""``b2f beat2 windows REC.npz --out ROOT``: one BEAT2 recording cut into a BEAT2 data set."""

from __future__ import annotations

import argparse
from pathlib import Path

from b2f.mocap.beat2 import MOTION_DIR, SPLIT_FILE, write_windows


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="b2f beat2",
        description="BEAT2 / BEAT-X data sets (smplxflame_30/*.npz + train_test_split.csv).")
    sub = p.add_subparsers(dest="cmd", required=True)
    w = sub.add_parser("windows", help="cut one recording into windows, its last part held out as test")
    w.add_argument("src", type=Path, help="a BEAT2 smplxflame_30 recording (.npz)")
    w.add_argument("--out", type=Path, required=True, help="new BEAT2 root (smplxflame_30/ and train_test_split.csv)")
    w.add_argument("--seconds", type=float, default=6.0, help="window length (default: %(default)g s)")
    w.add_argument("--test-fraction", type=float, default=0.25,
                   help="last share of the recording whose windows are 'test' (default: %(default)g)")
    return p


def main(argv: list[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    if a.seconds <= 0:
        raise ValueError(f"--seconds must be positive, got {a.seconds:g}")
    if not a.src.is_file():
        raise FileNotFoundError(f"{a.src}: recording not found")
    ids = write_windows(a.src, a.out, seconds=a.seconds, test_fraction=a.test_fraction)
    print(f"{a.out}: {len(ids)} windows of {a.seconds:g} s in {MOTION_DIR}/, split in {SPLIT_FILE}")
    return 0
