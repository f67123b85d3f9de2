"""Measure and draw what a captured face (BEAT2) becomes on screen: ``docs/captured_faces.md``'s numbers.

1. ``range.png``: per FLAME component (all 100 expressions and the jaw), the recording's 1-99 %
   range beside the range the embedded converter was trained on (the default map's image of
   [0, 1]^51), and the fraction of frames outside it.
2. A table (printed, and ``channels.csv``): the ARKit mouth and eye channels of the recording's
   face through the embedded converter (and, with ``--converter``, another one) beside a
   synthetic world's faces through the same converter: temporal std, and the share of jawOpen's
   motion power at the speech rhythm (2-8 Hz).
3. With ``--package PKG`` (a built study with a ``truth`` system), ``truth_strip.png``: the truth
   side's face close-up at 8 instants of one captured tournament video.

Usage::

    python scripts/captured_face_figures.py --out docs/img/captured [--package demo_out/study]
        [--converter ../shared/reference/flame_to_arkit_official.pt]
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from b2f.arkit.captured import map_image_range, range_report
from b2f.arkit.converter import ArkitConverter, face53_to_flame103
from b2f.arkit.names import ARKIT_NAMES
from b2f.mocap.importer import import_motion
from b2f.motion.features import face_features

RECORDING = Path(__file__).resolve().parents[1] / "b2f" / "data" / "captured" / "2_scott_0_1_1.npz"
CHANNELS = ("jawOpen", "mouthClose", "mouthFunnel", "mouthPucker", "mouthSmileLeft", "mouthLowerDownLeft",
            "eyeBlinkLeft", "browInnerUp")
FPS = 30.0


def speech_band_share(x: np.ndarray, lo: float = 2.0, hi: float = 8.0) -> float:
    """Share of the (mean-removed) signal's power between ``lo`` and ``hi`` Hz."""
    x = np.asarray(x, np.float64) - np.mean(x)
    power = np.abs(np.fft.rfft(x)) ** 2
    freq = np.fft.rfftfreq(len(x), 1.0 / FPS)
    total = power[freq > 0].sum()
    return float(power[(freq >= lo) & (freq <= hi)].sum() / total) if total > 0 else float("nan")


def channel_rows(tag: str, arkit: np.ndarray) -> list[dict]:
    names = list(ARKIT_NAMES)
    rows = []
    for ch in CHANNELS:
        x = arkit[:, names.index(ch)]
        rows.append({"face": tag, "channel": ch, "mean": round(float(x.mean()), 3), "std": round(float(x.std()), 3),
                     "speech_band_share": round(speech_band_share(x), 2)})
    return rows


def range_figure(flame: np.ndarray, out: Path) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lo, hi = map_image_range()
    rep = range_report(flame, lo, hi)
    q1, q99 = np.percentile(flame, [1, 99], axis=0)
    idx = np.arange(103)
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(12, 5.5), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    ax.fill_between(idx, lo, hi, step="mid", color="#9ecae1", label="embedded converter's training range")
    ax.vlines(idx, q1, q99, color="#d62728", lw=1.5, label="recording, 1-99 % of frames")
    ax.set_ylabel("coefficient value")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title("BEAT2 2_scott_0_1_1: FLAME expression 0-99 and jaw (100-102) vs the embedded converter's range")
    bx.bar(idx, rep.outside, color="#d62728")
    bx.set_ylabel("frames outside")
    bx.set_xlabel("FLAME component (0-99 expression, 100-102 jaw axis-angle)")
    bx.set_ylim(0, 1)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return {"outside_0_49": float(rep.outside[:50].mean()), "outside_50_99": float(rep.outside[50:100].mean()),
            "outside_jaw": float(rep.outside[100:].mean()), "summary": rep.summary()}


def synthetic_faces(n: int = 6) -> np.ndarray:
    """Faces ``(T, 53)`` of a small fresh synthetic world, concatenated."""
    from b2f.motion.motionx import find_clip_files, load_clip
    from b2f.synth.world import generate_world

    with tempfile.TemporaryDirectory() as tmp:
        generate_world(Path(tmp) / "w", n, seed=11, duration_s=8.0, progress=False)
        return np.concatenate([face_features(load_clip(p)) for p in find_clip_files(Path(tmp) / "w" / "motion_data")])


def truth_strip(package: Path, out: Path, instants: int = 8) -> Path:
    """The truth side's close-up at ``instants`` times of the first captured tournament video."""
    from PIL import Image

    from render.config import RenderConfig

    manifest = json.loads((package / "manifest.json").read_text())
    stim = next(s for s in manifest["stimuli"] if s["kind"] == "main" and "truth" in (s["side_a"], s["side_b"])
                and "static" in (s["side_a"], s["side_b"]))
    w2, h = stim["width"], stim["height"]
    raw = subprocess.run([shutil.which("ffmpeg"), "-v", "error", "-i", str(package / stim["file"]), "-f", "rawvideo",
                          "-pix_fmt", "rgb24", "-"], check=True, capture_output=True).stdout
    frames = np.frombuffer(raw, np.uint8).reshape(-1, h, w2, 3)
    side = 0 if stim["side_a"] == "truth" else 1
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    render = tomllib.loads(manifest["study_file"]).get("render", {})  # the package's [render] table
    rc = RenderConfig(width=w2 // 2, height=h, **{k: render[k] for k in ("inset_size", "inset_margin", "inset_border",
                                                                         "label_size") if k in render})
    x0, y0, x1, y1 = rc.inset_box()
    ox = side * (w2 // 2)
    picks = np.linspace(0, len(frames) - 1, instants).round().astype(int)
    tiles = [Image.fromarray(frames[t, y0:y1, ox + x0:ox + x1]).resize((192, 192), Image.Resampling.LANCZOS)
             for t in picks]
    sheet = Image.new("RGB", (192 * len(tiles), 192), "white")
    for k, tile in enumerate(tiles):
        sheet.paste(tile, (192 * k, 0))
    sheet.save(out)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("docs/img/captured"))
    p.add_argument("--package", type=Path, help="a built study with a truth system (for truth_strip.png)")
    p.add_argument("--converter", type=Path, help="also measure this FLAME->ARKit converter (e.g. the authors')")
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    clip = import_motion(RECORDING)
    flame = clip.capture.flame103()
    print(json.dumps(range_figure(flame, args.out / "range.png"), indent=1))
    embedded = ArkitConverter.from_checkpoint(None)
    rows = channel_rows("BEAT2 recording, embedded converter", embedded.convert_flame(flame))
    rows += channel_rows("synthetic world, embedded converter", embedded.convert_flame(face53_to_flame103(synthetic_faces())))
    if args.converter is not None:
        other = ArkitConverter.from_checkpoint(args.converter)
        rows += channel_rows(f"BEAT2 recording, {args.converter.name}", other.convert_flame(flame))
    with (args.out / "channels.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    for r in rows:
        print(f"{r['face']:<46} {r['channel']:<20} mean {r['mean']:.3f} std {r['std']:.3f} "
              f"2-8 Hz {r['speech_band_share']:.2f}")
    if args.package is not None:
        from render.gl import configure

        configure()
        print(truth_strip(args.package, args.out / "truth_strip.png"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
