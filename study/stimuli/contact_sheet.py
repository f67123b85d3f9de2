"""The contact sheet: every pair of a study package on one PNG, for the researcher to check.

One tile per pair (the poster of the order with the method on side A), grouped by experiment,
captioned with the pair and the condition on each side; the practice trial comes last.
"""

from __future__ import annotations

from pathlib import Path

from PIL import Image, ImageDraw, ImageFont

from contracts.files import atomic_open
from study.manifest.model import Manifest

TILE_WIDTH = 360
COLUMNS = 4
CAPTION = 34
PAD = 8


def write_contact_sheet(manifest: Manifest, package_dir: Path, out_png: Path) -> Path:
    """Draw the contact sheet of ``manifest`` (posters read from ``package_dir``) to ``out_png``."""
    tiles: list[tuple[str, str, Path]] = []
    for stim in manifest.stimuli:
        if stim.method_side == "A" and stim.poster:
            group = stim.experiment or stim.kind
            tiles.append((f"{group} | {stim.clip}", f"A: {stim.side_a}   B: {stim.side_b}",
                          package_dir / stim.poster))
    if manifest.practice is not None and manifest.practice.poster:
        tiles.append(("practice", "", package_dir / manifest.practice.poster))
    if not tiles:
        raise ValueError(f"{package_dir}: no posters to put on a contact sheet")

    with Image.open(tiles[0][2]) as first:
        tile_h = max(2, round(TILE_WIDTH * first.height / first.width))
    cols = min(COLUMNS, len(tiles))
    rows = -(-len(tiles) // cols)
    header = 40
    sheet = Image.new("RGB", (cols * (TILE_WIDTH + PAD) + PAD, header + rows * (tile_h + CAPTION + PAD) + PAD),
                      (245, 245, 245))
    draw = ImageDraw.Draw(sheet)
    font = ImageFont.load_default(size=14)
    title_font = ImageFont.load_default(size=20)
    draw.text((PAD, 10), f"{manifest.study.title} ({manifest.study.id}): {len(tiles)} pairs",
              fill=(20, 20, 20), font=title_font)
    for i, (line1, line2, poster) in enumerate(tiles):
        r, c = divmod(i, cols)
        x = PAD + c * (TILE_WIDTH + PAD)
        y = header + r * (tile_h + CAPTION + PAD)
        with Image.open(poster) as img:
            sheet.paste(img.convert("RGB").resize((TILE_WIDTH, tile_h), Image.Resampling.LANCZOS), (x, y))
        draw.text((x, y + tile_h + 2), line1, fill=(20, 20, 20), font=font)
        draw.text((x, y + tile_h + 17), line2, fill=(70, 70, 70), font=font)

    out_png = Path(out_png)
    with atomic_open(out_png) as fh:
        sheet.save(fh, format="PNG")
    return out_png
