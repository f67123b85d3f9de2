"""Generated faces as files other tools read (``b2f export-faces``: :mod:`b2f.export.cli`).

From a generated FLAME face (``.npz`` with ``expression (T, 50)``, ``jaw (T, 3)``, ``fps``,
``meta_json``; see ``docs/architecture.md``) write, into ``--out-dir``:

* ``<stem>_arkit.csv`` — ARKit weights in the Live Link Face CSV layout (:mod:`b2f.arkit.livelink`);
* ``<stem>_arkit.json`` — the same weights as JSON (52 names, frame-major list);
* ``<stem>_arkit.npz`` — clamped ``arkit (T, 52)``, raw converter output ``arkit_raw (T, 51)``;
* ``<stem>_motionx.npy`` — a Motion-X ``(T, 322)`` clip: body from ``--body``, face
  (``face_expr``, ``pose_jaw``) from B2F;
* ``<stem>_body.bvh`` — the body of ``--body`` as BVH (:mod:`b2f.mocap.bvh_writer`);
* ``<stem>_<rig>.csv`` for each ``--rig`` map (:mod:`b2f.arkit.rig_maps`).

ARKit weights come from the FLAME->ARKit converter (``--converter``; default: the embedded one)
and are clamped to [0, 1] in every ARKit file (the converter's raw outputs can be slightly
negative; ``arkit_raw`` keeps them). ``tongueOut`` is written as 0.
"""

from __future__ import annotations

import io
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from b2f.arkit.converter import ArkitConverter, clamp_arkit
from b2f.arkit.livelink import livelink_csv_text
from b2f.arkit.names import ARKIT_NAMES, ARKIT_NAMES_52
from b2f.arkit.rig_maps import load_rig_map
from b2f.mocap.bvh_writer import bvh_text, write_bvh
from b2f.mocap.cache import load_any_clip
from b2f.motion.motionx import MotionXClip, save_clip
from contracts.face import EXPR_DIM, JAW_DIM
from contracts.files import atomic_write_bytes

log = logging.getLogger(__name__)

FORMATS = ("csv", "json", "npz", "motionx", "bvh")
DEFAULT_FORMATS = ("csv", "json", "npz")
JSON_FORMAT = "b2f-arkit-json"


@dataclass
class FaceFile:
    """A generated face: ``expression (T, 50)``, ``jaw (T, 3)`` float32, ``fps``, metadata."""

    expression: np.ndarray
    jaw: np.ndarray
    fps: int = 30
    meta: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None

    @property
    def n_frames(self) -> int:
        return int(self.expression.shape[0])

    @property
    def face53(self) -> np.ndarray:
        """``(T, 53)`` internal order ``[expr 50, jaw 3]``."""
        return np.concatenate([self.expression, self.jaw], axis=1).astype(np.float32)


def load_face_npz(path: str | Path) -> FaceFile:
    """Read a generated face file; ``ValueError`` naming the file on any problem."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: face file not found")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except Exception as exc:  # noqa: BLE001 - numpy raises many types for a bad file
        raise ValueError(f"{path}: unreadable face .npz ({exc.__class__.__name__})") from None
    for key in ("expression", "jaw"):
        if key not in data:
            raise ValueError(f"{path}: face file has no {key!r} array (keys: {', '.join(sorted(data))})")
    expr, jaw = np.asarray(data["expression"]), np.asarray(data["jaw"])
    if expr.ndim != 2 or expr.shape[1] != EXPR_DIM or jaw.shape != (expr.shape[0], JAW_DIM):
        raise ValueError(f"{path}: expected expression (T, 50) and jaw (T, 3), got {expr.shape} and {jaw.shape}")
    if expr.shape[0] == 0:
        raise ValueError(f"{path}: face file has no frames")
    if not (np.isfinite(expr).all() and np.isfinite(jaw).all()):
        raise ValueError(f"{path}: face file has NaN or inf")
    fps = int(np.asarray(data.get("fps", 30)).item())
    meta: dict[str, Any] = {}
    if "meta_json" in data:
        try:
            meta = json.loads(str(np.asarray(data["meta_json"]).item()))
        except (ValueError, TypeError):
            raise ValueError(f"{path}: meta_json is not valid JSON") from None
    return FaceFile(expression=expr.astype(np.float32), jaw=jaw.astype(np.float32), fps=fps, meta=meta, path=path)


def arkit52_from_raw(raw51: np.ndarray) -> np.ndarray:
    """Raw converter output ``(T, 51)`` -> clamped ``(T, 52)`` in :data:`ARKIT_NAMES_52` order
    (``tongueOut`` = 0), clamped as the converter clamps (:func:`b2f.arkit.converter.clamp_arkit`)."""
    raw51 = np.asarray(raw51, dtype=np.float32)
    out = np.zeros((raw51.shape[0], len(ARKIT_NAMES_52)), dtype=np.float32)
    out[:, : len(ARKIT_NAMES)] = clamp_arkit(raw51)
    return out


# --------------------------------------------------------------------------------------------
# Writers (each atomic)


_atomic_write = atomic_write_bytes


def write_arkit_csv(path: Path, arkit52: np.ndarray, fps: int = 30) -> Path:
    """Live Link Face CSV of clamped ``arkit52 (T, 52)``."""
    return _atomic_write(path, livelink_csv_text(arkit52, fps).encode())


def write_arkit_json(path: Path, arkit52: np.ndarray, fps: int, source: dict[str, Any]) -> Path:
    """JSON: ``{"format", "version", "fps", "n_frames", "names" (52), "frames" [[52]...],
    "range", "source"}``."""
    payload = {
        "format": JSON_FORMAT,
        "version": 1,
        "fps": fps,
        "n_frames": int(arkit52.shape[0]),
        "names": list(ARKIT_NAMES_52),
        "frames": np.round(arkit52.astype(np.float64), 6).tolist(),
        "range": [0.0, 1.0],
        "source": source,
    }
    return _atomic_write(path, (json.dumps(payload, indent=None) + "\n").encode())


def write_arkit_npz(path: Path, arkit52: np.ndarray, raw51: np.ndarray, fps: int, source: dict[str, Any]) -> Path:
    """NPZ: ``arkit (T, 52)`` clamped, ``arkit_raw (T, 51)``, ``names``, ``raw_names``, ``fps``,
    ``meta_json``."""
    buf = io.BytesIO()
    np.savez(
        buf,
        arkit=arkit52.astype(np.float32),
        arkit_raw=np.asarray(raw51, dtype=np.float32),
        names=np.array(ARKIT_NAMES_52),
        raw_names=np.array(ARKIT_NAMES),
        fps=np.int64(fps),
        meta_json=np.array(json.dumps(source)),
    )
    return _atomic_write(path, buf.getvalue())


def write_rig_csv(path: Path, arkit52: np.ndarray, rig: str, fps: int) -> Path:
    """``frame,time_s,<target keys...>`` for one rig map, values clamped to [0, 1]."""
    rig_map = load_rig_map(rig)
    values = rig_map.apply(arkit52)
    lines = [",".join(["frame", "time_s", *rig_map.targets])]
    for i, row in enumerate(values):
        lines.append(",".join([str(i), f"{i / fps:.6f}", *(f"{v:.6f}" for v in row)]))
    return _atomic_write(path, ("\n".join(lines) + "\n").encode())


def merge_motionx(body_path: str | Path, face: FaceFile):
    """Body clip with its face replaced by ``face``: returns a :class:`b2f.motion.motionx.MotionXClip`
    whose ``face_expr`` / ``pose_jaw`` come from B2F and everything else from the body clip."""
    body = load_any_clip(body_path)  # Motion-X, or BVH / AMASS imported (cached)
    if body.n_frames != face.n_frames:
        raise ValueError(f"{body_path}: body clip has {body.n_frames} frames but the face has {face.n_frames}")
    if face.fps != round(body.fps):
        raise ValueError(f"{body_path}: face is at {face.fps} fps, the Motion-X clip at {body.fps:g} fps")
    fields = {n: getattr(body, n).copy() for n in ("root_orient", "pose_body", "pose_hand", "face_shape", "trans", "betas")}
    return MotionXClip(**fields, pose_jaw=face.jaw.copy(), face_expr=face.expression.copy(), name=body.name, fps=body.fps)


# --------------------------------------------------------------------------------------------


def output_paths(stem: str, out_dir: Path, formats: tuple[str, ...], rigs: tuple[str, ...] = ()) -> dict[str, Path]:
    """File each requested format goes to."""
    names = {
        "csv": f"{stem}_arkit.csv",
        "json": f"{stem}_arkit.json",
        "npz": f"{stem}_arkit.npz",
        "motionx": f"{stem}_motionx.npy",
        "bvh": f"{stem}_body.bvh",
    }
    out = {f: out_dir / names[f] for f in formats}
    out.update({f"rig:{r}": out_dir / f"{stem}_{Path(r).stem}.csv" for r in rigs})
    return out


def export_face(
    face_path: str | Path,
    out_dir: str | Path,
    formats: tuple[str, ...] = DEFAULT_FORMATS,
    body: str | Path | None = None,
    converter: str | Path | None = None,
    rigs: tuple[str, ...] = (),
    overwrite: bool = False,
) -> dict[str, Path]:
    """Export one generated face; returns ``{format: path}`` of the files written.

    Raises
    ------
    ValueError : unknown format, a format that needs ``body`` without it, bad input files.
    FileExistsError : an output exists and ``overwrite`` is false (nothing is written then).
    """
    unknown = [f for f in formats if f not in FORMATS]
    if unknown:
        raise ValueError(f"unknown export format(s) {', '.join(unknown)}; choose from {', '.join(FORMATS)}")
    if not formats and not rigs:
        raise ValueError("nothing to export: no formats and no rig maps given")
    if ("motionx" in formats or "bvh" in formats) and body is None:
        raise ValueError("formats 'motionx' and 'bvh' need the body clip (--body CLIP.npy)")
    face = load_face_npz(face_path)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = output_paths(Path(face_path).stem, out_dir, tuple(formats), tuple(rigs))
    existing = [str(p) for p in paths.values() if p.exists()]
    if existing and not overwrite:
        raise FileExistsError(f"{existing[0]}: already exists (use --force to overwrite)")

    written: dict[str, Path] = {}
    needs_arkit = bool(rigs) or any(f in formats for f in ("csv", "json", "npz"))
    if needs_arkit:
        conv = ArkitConverter.from_checkpoint(converter)
        raw = conv.convert_raw(face.face53)  # (T, 51) the network's output, unclamped
        arkit52 = arkit52_from_raw(raw)  # (T, 52) clamped
        source = {
            "face": str(face_path),
            "converter": conv.source,
            "face_meta": face.meta,
            "clamped": [0.0, 1.0],
            "raw_range": [float(raw.min()), float(raw.max())],
        }
        if "csv" in formats:
            written["csv"] = write_arkit_csv(paths["csv"], arkit52, face.fps)
        if "json" in formats:
            written["json"] = write_arkit_json(paths["json"], arkit52, face.fps, source)
        if "npz" in formats:
            written["npz"] = write_arkit_npz(paths["npz"], arkit52, raw, face.fps, source)
        for rig in rigs:
            written[f"rig:{rig}"] = write_rig_csv(paths[f"rig:{rig}"], arkit52, rig, face.fps)
    if "motionx" in formats:
        written["motionx"] = save_clip(merge_motionx(body, face), paths["motionx"])
    if "bvh" in formats:
        clip = load_any_clip(body)
        written["bvh"] = write_bvh(paths["bvh"], bvh_text(clip.root_orient, clip.pose_body, clip.trans, fps=clip.fps))
    for name, p in written.items():
        log.info("export %s -> %s", name, p)
    return written

