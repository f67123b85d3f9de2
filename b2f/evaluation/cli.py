"""``b2f evaluate``: the paper's measures for one or more checkpoints, as one table."""

from __future__ import annotations

import argparse
from pathlib import Path

from b2f.evaluation.evaluate import evaluate, format_table, write_csv


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="b2f evaluate", description=__doc__.split("\n")[0])
    p.add_argument("--ckpt", action="append", type=Path, required=True, help="checkpoint (repeat to compare)")
    p.add_argument("--data", type=Path, required=True, help="dataset folder")
    p.add_argument("--split", choices=("auto", "heldout", "all"), default="auto")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-clips", type=int)
    p.add_argument("--csv", type=Path, help="also write the table as CSV")
    p.add_argument("--fit-data", type=Path, action="append",
                   help="fit the ridge anchor on every clip of this folder (repeat for several; default: the "
                   "checkpoint's training clips)")
    p.add_argument("--no-anchor", action="store_true", help="leave the ridge anchor row out")
    a = p.parse_args(argv)
    fit = a.fit_data[0] if a.fit_data and len(a.fit_data) == 1 else a.fit_data
    rows = evaluate(a.ckpt, a.data, a.split, a.seed, a.max_clips, anchor=not a.no_anchor, fit_data=fit)
    print(format_table(rows))
    if a.csv:
        write_csv(rows, a.csv)
    return 0
