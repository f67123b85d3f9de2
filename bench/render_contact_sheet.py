"""Before/after contact sheet of the renderer: the same frames of a real clip on a real character.

Two steps, so the "before" is the renderer as it was (an earlier commit's ``render/`` on
``PYTHONPATH``), not an imitation of it:

    # frames with the renderer on the path (uses only APIs both versions have)
    .venv/bin/python bench/render_contact_sheet.py frames --out after.npz \
        --body CLIP.bvh --character ../shared/characters/rpm_visemes.glb
    git archive <before-commit> render | tar -x -C /tmp/before
    PYTHONPATH=/tmp/before .venv/bin/python bench/render_contact_sheet.py frames --out before.npz ...
    # the sheet: rows before / after at the study size, then 2x zooms of the same regions
    .venv/bin/python bench/render_contact_sheet.py sheet before.npz after.npz --out docs/img/render_before_after.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def render_frames(body: Path, character: Path | None, size: int, frames: list[int], smile: float) -> dict:
    """Composed A|B frames (A: a held smile, B: neutral) at ``frames`` of ``body``; the render's
    own inset box, so the sheet can zoom the face."""
    from render.gl import configure

    configure()
    from b2f.arkit.names import ARKIT_NAMES
    from b2f.mocap.cache import load_any_clip
    from render.config import RenderConfig
    from render.motion import BodyMotion, SideSpec
    from render.stimulus import PairRenderer, gl_context

    motion = BodyMotion.from_clip(load_any_clip(body))
    t = min(motion.n_frames, max(frames) + 1)
    motion = motion.take(np.arange(t))
    smile_face = np.zeros((t, len(ARKIT_NAMES)), np.float32)
    for name in ("mouthSmileLeft", "mouthSmileRight", "cheekSquintLeft", "cheekSquintRight"):
        smile_face[:, ARKIT_NAMES.index(name)] = smile
    config = RenderConfig.for_size(size, size, character=character)
    pair = PairRenderer(SideSpec(motion, smile_face), SideSpec(motion, np.zeros_like(smile_face)), config)
    keep, heads = [], []
    with gl_context(config) as gl:
        for i, frame in enumerate(pair.frames(gl)):
            if i in frames:
                keep.append(frame.copy())
                heads.append(pair.face_box(0, i))  # the head in side A's body view
            if i >= max(frames):
                break
    return {"frames": np.stack(keep), "index": np.array(frames), "inset_box": np.array(config.inset_box()),
            "width": config.width, "head_box": np.array(heads)}


def sheet(before: dict, after: dict, zoom: int = 2, note: str = "") -> np.ndarray:
    """Rows: before, after (the composed frames at their size); then, per frame, side A's inset
    and the body view around the head (an inset-sized window) of before and after at ``zoom`` x
    (nearest neighbour, pixels as they are). ``note``: a second title line (what before/after are)."""
    from PIL import Image, ImageDraw, ImageFont

    font = ImageFont.load_default(size=16)
    fb, fa = before["frames"], after["frames"]
    h = max(fb.shape[1], fa.shape[1])
    sizes = [int(d["inset_box"][3] - d["inset_box"][1]) for d in (before, after)]
    zoom_row_h = zoom * max(sizes)
    col_w = max(fb.shape[2], fa.shape[2], zoom * (2 * max(sizes) + 4))
    label_w, top = 90, 52
    n = len(fa)
    width = label_w + n * (col_w + 8)
    height = top + 2 * (h + 8) + 2 * (zoom_row_h + 8)
    img = Image.new("RGB", (width, height), (250, 250, 250))
    draw = ImageDraw.Draw(img)
    draw.text((8, 6), "the same frames at the study size (each side as encoded); below: "
              f"{zoom}x zoom of side A, left the inset, right the body view around the head",
              fill=(20, 20, 20), font=font)
    if note:
        draw.text((8, 28), note, fill=(20, 20, 20), font=font)
    y = top
    for name, frames in (("before", fb), ("after", fa)):
        draw.text((8, y + h // 2), name, fill=(20, 20, 20), font=font)
        for k, f in enumerate(frames):
            img.paste(Image.fromarray(np.ascontiguousarray(f)), (label_w + k * (col_w + 8), y))
        y += h + 8
    for name, data in ((f"before {zoom}x", before), (f"after {zoom}x", after)):
        draw.text((8, y + zoom_row_h // 2), name, fill=(20, 20, 20), font=font)
        bx0, by0, bx1, by1 = (int(v) for v in data["inset_box"])
        side = int(data["width"])
        for k, f in enumerate(data["frames"]):
            fh = f.shape[0]
            inset = f[by0:by1, bx0:bx1]
            s = by1 - by0
            hx0, hy0, hx1, hy1 = (int(v) for v in data["head_box"][k])
            cx = int(np.clip((hx0 + hx1) // 2 - s // 2, 0, side - s))
            cy = int(np.clip((hy0 + hy1) // 2 - s // 3, 0, fh - s))
            body = f[cy:cy + s, cx:cx + s]
            tile = np.concatenate([inset, np.full((s, 4, 3), 250, np.uint8), body], axis=1)
            tile = np.repeat(np.repeat(tile, zoom, 0), zoom, 1)
            img.paste(Image.fromarray(np.ascontiguousarray(tile)), (label_w + k * (col_w + 8), y))
        y += zoom_row_h + 8
    return np.asarray(img)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    f = sub.add_parser("frames", help="render the frames with the render/ on the path")
    f.add_argument("--body", type=Path, required=True)
    f.add_argument("--character", type=Path, default=None)
    f.add_argument("--size", type=int, default=344, help="pixels per side (the study size docs/participant.md recommends)")
    f.add_argument("--frames", type=int, nargs="+", default=[40, 75, 110])
    f.add_argument("--smile", type=float, default=0.8)
    f.add_argument("--out", type=Path, required=True)
    s = sub.add_parser("sheet", help="compose the before/after sheet")
    s.add_argument("before", type=Path)
    s.add_argument("after", type=Path)
    s.add_argument("--out", type=Path, required=True)
    s.add_argument("--note", default="", help="a second title line: what before and after are")
    args = p.parse_args(argv)
    if args.cmd == "frames":
        np.savez_compressed(args.out, **render_frames(args.body, args.character, args.size, sorted(args.frames), args.smile))
        return 0
    from PIL import Image

    with np.load(args.before) as b, np.load(args.after) as a:
        out = sheet(dict(b), dict(a), note=args.note)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(out).save(args.out, optimize=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
