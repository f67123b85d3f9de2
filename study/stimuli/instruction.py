"""Instructed-response catch videos: a visible instruction burned into every frame.

The instruction (e.g. "Attention check: for this video, please answer “Strongly A” to every
question.") is drawn as a banner across the bottom of the composed side-by-side frame, on the
rendered video and its poster, and the video is re-encoded with the same settings (H.264, yuv420p,
``+faststart``, the study's frame rate), so it plays in every browser like the other stimuli.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from render.config import RenderConfig
from render.video import VideoWriter
from study.manifest.media import decode_video

BANNER_FRACTION = 0.16  # of the frame height


def _font(size: int):
    return ImageFont.load_default(size=size)


def _wrap(text: str, font, width: int, draw) -> list[str]:
    lines: list[str] = []
    for word in text.split():
        trial = f"{lines[-1]} {word}" if lines else word
        if lines and draw.textlength(trial, font=font) <= width:
            lines[-1] = trial
        else:
            lines.append(word)
    return lines


def draw_banner(frame: np.ndarray, text: str) -> np.ndarray:
    """Return ``frame (H, W, 3) uint8`` with ``text`` in a dark banner along the bottom."""
    h, w = frame.shape[:2]
    img = Image.fromarray(np.ascontiguousarray(frame[..., :3]))
    draw = ImageDraw.Draw(img)
    band = max(24, int(round(h * BANNER_FRACTION)))
    size = max(10, band // 3)
    font = _font(size)
    lines = _wrap(text, font, w - 2 * size, draw)
    while len(lines) * (size + 4) > band - 4 and size > 8:
        size -= 1
        font = _font(size)
        lines = _wrap(text, font, w - 2 * size, draw)
    draw.rectangle((0, h - band, w, h), fill=(20, 20, 28))
    y = h - band + (band - len(lines) * (size + 4)) // 2
    for line in lines:
        tw = draw.textlength(line, font=font)
        draw.text(((w - tw) / 2, y), line, fill=(255, 230, 90), font=font)
        y += size + 4
    return np.asarray(img)


def burn_in_instruction(video: Path, poster: Path | None, text: str, config: RenderConfig) -> None:
    """Rewrite ``video`` (and ``poster``) in place with the instruction banner on every frame.

    ``config`` is the ``RenderConfig`` the video was rendered with (frame rate, crf, preset,
    ffmpeg binary); the re-encode uses ``render.video.VideoWriter`` like every other stimulus.
    """
    video = Path(video)
    frames = decode_video(video)  # (T, H, W, 3)
    h, w = frames.shape[1:3]
    out = video.with_name(f"{video.stem}.instructed{video.suffix}")
    try:
        with VideoWriter(out, w, h, config) as writer:
            for frame in frames:
                writer.write(np.ascontiguousarray(draw_banner(frame, text)))
        os.replace(out, video)
    finally:
        out.unlink(missing_ok=True)
    if poster is not None and Path(poster).is_file():
        with Image.open(poster) as img:
            arr = np.asarray(img.convert("RGB"))
        Image.fromarray(draw_banner(arr, text)).save(poster, format="PNG")
