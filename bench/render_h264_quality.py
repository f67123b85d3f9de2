"""How much of the face H.264 keeps: the same rendered A|B frames encoded at several CRFs (the
renderer's own encoder, ``render.video.VideoWriter``), decoded, and compared with the frames as
rendered, over the face close-ups (both insets) and over the whole frame.

    .venv/bin/python bench/render_h264_quality.py [--character ../shared/characters/rpm_visemes.glb] \\
        [--size 512] [--seconds 2] [--crf 23 20 18 16]

Prints per CRF: PSNR (dB) of the insets and of the frame, the insets' 99th-percentile absolute
error (grey levels), the bitrate and the encoder's CPU milliseconds per frame.
"""

from __future__ import annotations

import argparse
import dataclasses
import resource
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np


def _psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return float("inf") if mse == 0 else 10 * np.log10(255.0**2 / mse)


def _decode(ffmpeg: str, path: Path, width: int, height: int) -> np.ndarray:
    raw = subprocess.run([ffmpeg, "-v", "error", "-i", str(path), "-f", "rawvideo", "-pix_fmt", "rgb24", "-"],
                         check=True, capture_output=True).stdout
    return np.frombuffer(raw, np.uint8).reshape(-1, height, width, 3)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--character", type=Path, default=None)
    p.add_argument("--size", type=int, default=512)
    p.add_argument("--seconds", type=float, default=2.0)
    p.add_argument("--crf", type=int, nargs="+", default=[23, 20, 18, 16])
    p.add_argument("--preset", nargs="+", default=None, help="x264 presets to compare (default: the config's)")
    p.add_argument("--png", type=Path, default=None,
                   help="also write side A's inset of the middle frame, as rendered and per CRF, at 3x")
    args = p.parse_args(argv)

    from render.gl import configure

    configure()
    from render.avatar.expressions import expression_weights
    from render.conditions import condition_side
    from render.config import RenderConfig
    from render.motion import demo_body
    from render.stimulus import render_pair_frames
    from render.video import VideoWriter, ffmpeg_executable

    kw = {"character": args.character} if args.character else {}
    cfg = RenderConfig.for_size(args.size, args.size, **kw)
    t = int(round(args.seconds * cfg.fps))
    phase = np.sin(np.arange(t) / 9.0)[:, None]
    face = (np.clip(phase, 0, 1) * expression_weights("happy")
            + np.clip(-phase, 0, 1) * expression_weights("surprised")).astype(np.float32)
    body = demo_body(t)
    frames = render_pair_frames(condition_side("aligned", body, face), condition_side("static", body), cfg)
    width, height = cfg.frame_size
    x0, y0, x1, y1 = cfg.inset_box()
    b = cfg.inset_border
    insets = [np.s_[:, y0 + b:y1 - b, k * cfg.width + x0 + b:k * cfg.width + x1 - b] for k in (0, 1)]
    ffmpeg = ffmpeg_executable(cfg)
    print(f"{t} frames of {width}x{height}, inset {cfg.inset_size} px, preset {cfg.preset}, "
          f"character {args.character.name if args.character else 'mannequin'}")
    print("preset     crf  inset PSNR dB  frame PSNR dB  inset p99 |error|  kbit/s  encode ms CPU/frame")
    mid = t // 2
    tiles = [frames[mid][insets[0][1:]]]
    with tempfile.TemporaryDirectory() as tmp:
        for preset, crf in [(p_, c_) for p_ in (args.preset or [cfg.preset]) for c_ in args.crf]:
            c = dataclasses.replace(cfg, crf=crf, preset=preset)
            out = Path(tmp) / f"{preset}-crf{crf}.mp4"
            r0, c0 = resource.getrusage(resource.RUSAGE_CHILDREN), time.process_time()
            with VideoWriter(out, width, height, c) as w:
                for f in frames:
                    w.write(f)
            r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = (r1.ru_utime + r1.ru_stime - r0.ru_utime - r0.ru_stime) + (time.process_time() - c0)
            dec = _decode(ffmpeg, out, width, height)
            n = min(len(dec), len(frames))
            ins_src = np.concatenate([frames[:n][s] for s in insets], axis=2)
            ins_dec = np.concatenate([dec[:n][s] for s in insets], axis=2)
            p99 = float(np.percentile(np.abs(ins_src.astype(int) - ins_dec.astype(int)), 99))
            kbps = out.stat().st_size * 8 / 1000 / (n / cfg.fps)
            tiles.append(dec[mid][insets[0][1:]])
            print(f"{preset:9s}  {crf:3d}  {_psnr(ins_src, ins_dec):13.2f}  {_psnr(frames[:n], dec[:n]):13.2f}  "
                  f"{p99:16.0f}  {kbps:6.0f}  {1e3 * cpu / n:19.1f}")
    if args.png:
        from PIL import Image

        strip = np.concatenate([np.pad(x, ((0, 0), (0, 4), (0, 0)), constant_values=250) for x in tiles], axis=1)
        args.png.parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(np.repeat(np.repeat(strip, 3, 0), 3, 1)).save(args.png)
        print(f"{args.png}: side A's inset at frame {mid}, as rendered, then CRF " + ", ".join(map(str, args.crf)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
