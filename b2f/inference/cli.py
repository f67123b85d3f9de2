"""The inference room's commands: ``b2f generate`` (:func:`generate_main`) and ``b2f style`` (:func:`style_main`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from b2f.inference.face_generator import DEFAULT_OVERLAP, DEFAULT_WINDOW, FaceGenerator
from b2f.inference.generate import generate_file, load_style
from b2f.inference.style_codes import interpolate, load_embedding, perturb, save_embedding
from b2f.inference.style_references import STYLE_REFERENCES, resolve_style_source

GENERATE_HELP = "``b2f generate``: facial motion for a body clip with a style reference, written as ``.npz``."
STYLE_HELP = "``b2f style``: style embeddings — embed a reference, interpolate two, perturb one; list the shipped references."
#: what a style argument may be (a shipped reference's name works for a BVH-only user)
STYLE_SOURCE = f"Motion-X clip with a face, paired capture .npz, style-embedding .npz, or a shipped reference ({'|'.join(STYLE_REFERENCES)})"


def generate_main(argv: list[str] | None = None) -> int:
    """Run ``b2f generate``: write FACE.npz for a body clip and a style reference."""
    p = argparse.ArgumentParser(prog="b2f generate", description=GENERATE_HELP)
    p.add_argument("--ckpt", type=Path, help="b2f checkpoint (default: the embedded default model)")
    p.add_argument("--body", type=Path, required=True, help="body clip: Motion-X .npy/.npz, .bvh or AMASS .npz (imported on the fly)")
    p.add_argument("--style", type=resolve_style_source, required=True, help=STYLE_SOURCE)
    p.add_argument("--out", type=Path, required=True, help="output FACE.npz")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--window", type=int, default=DEFAULT_WINDOW, help="window frames (0 = whole sequence)")
    p.add_argument("--overlap", type=int, default=DEFAULT_OVERLAP)
    a = p.parse_args(argv)
    for f in (a.body, a.style):
        if not f.is_file():
            raise FileNotFoundError(f"{f}: file not found")
    print(generate_file(a.ckpt, a.body, a.style, a.out, a.seed, a.window, a.overlap))
    return 0


def style_main(argv: list[str] | None = None) -> int:
    """Run ``b2f style embed|interpolate|perturb|list``."""
    p = argparse.ArgumentParser(prog="b2f style", description=STYLE_HELP)
    sub = p.add_subparsers(dest="cmd", required=True)
    e = sub.add_parser("embed", help="style code of a reference clip")
    e.add_argument("--ckpt", type=Path, help="checkpoint (default: embedded default)")
    e.add_argument("--style", type=resolve_style_source, required=True, help=STYLE_SOURCE)
    e.add_argument("--out", type=Path, required=True, help="embedding .npz")
    i = sub.add_parser("interpolate", help="(1 - ratio) A + ratio B")
    i.add_argument("--ckpt", type=Path)
    i.add_argument("a", type=resolve_style_source, help="clip, embedding or shipped reference")
    i.add_argument("b", type=resolve_style_source, help="clip, embedding or shipped reference")
    i.add_argument("--ratio", type=float, required=True)
    i.add_argument("--out", type=Path, required=True)
    q = sub.add_parser("perturb", help="change the active entry of k of the one-hot groups")
    q.add_argument("src", type=Path, help="embedding .npz")
    q.add_argument("--k", type=int, required=True)
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--out", type=Path, required=True)
    sub.add_parser("list", help="the shipped style references (names for --style and [style] reference)")
    a = p.parse_args(argv)
    if a.cmd == "list":
        for ref in STYLE_REFERENCES.values():
            print(f"{ref.name}: {ref.description} ({ref.path}; from {ref.source})")
        return 0
    if a.cmd == "perturb":
        code, meta = load_embedding(a.src)
        groups = meta.get("groups", 12)
        new, changed = perturb(code, a.k, groups, meta.get("classes", code.size // groups), a.seed)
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
