"""``b2f style``: style embeddings — embed a reference, interpolate two, perturb one."""

from __future__ import annotations

import argparse
from pathlib import Path

from b2f.generate_cli import load_style
from b2f.inference import FaceGenerator
from b2f.style_tools import interpolate, load_embedding, perturb, save_embedding


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="b2f style", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    e = sub.add_parser("embed", help="style code of a reference clip")
    e.add_argument("--ckpt", type=Path, help="checkpoint (default: embedded default)")
    e.add_argument("--style", type=Path, required=True, help="Motion-X clip")
    e.add_argument("--out", type=Path, required=True, help="embedding .npz")
    i = sub.add_parser("interpolate", help="(1 - ratio) A + ratio B")
    i.add_argument("--ckpt", type=Path)
    i.add_argument("a", type=Path, help="clip or embedding")
    i.add_argument("b", type=Path, help="clip or embedding")
    i.add_argument("--ratio", type=float, required=True)
    i.add_argument("--out", type=Path, required=True)
    q = sub.add_parser("perturb", help="change the active entry of k of the one-hot groups")
    q.add_argument("src", type=Path, help="embedding .npz")
    q.add_argument("--k", type=int, required=True)
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--out", type=Path, required=True)
    a = p.parse_args(argv)
    if a.cmd == "perturb":
        code, meta = load_embedding(a.src)
        groups = meta.get("groups", 12)
        new, changed = perturb(code, a.k, groups, code.size // groups, a.seed)
        print(save_embedding(a.out, new, {**meta, "perturbed_groups": changed, "perturb_seed": a.seed,
                                          "source": str(a.src)}))
        return 0
    gen = FaceGenerator.from_checkpoint(a.ckpt)
    base = {"checkpoint_sha256": gen.sha256, "groups": gen.config.style_groups,
            "classes": gen.config.style_classes}
    if a.cmd == "embed":
        code, _ = load_style(gen, a.style)
        print(save_embedding(a.out, code, {**base, "source": str(a.style)}))
    else:
        ca, _ = load_style(gen, a.a)
        cb, _ = load_style(gen, a.b)
        print(save_embedding(a.out, interpolate(ca, cb, a.ratio),
                             {**base, "source": [str(a.a), str(a.b)], "ratio": a.ratio}))
    return 0
