"""The paper's measures for one or more checkpoints, as one table (``b2f evaluate``: :mod:`b2f.evaluation.cli`).

For every clip: the clip's own body with its own face as style ("aligned", the paper's
protocol), a body from another clip under a seeded derangement with the clip's own face as style
("deranged", the misalignment question), and a static face (the training data's mean face).
Measures on the 50 expression coefficients: frame-wise ℓ2 error and std-dev difference
(``b2f.evaluation.metrics``). Where clips carry persona labels (``texts/emotion``), the style-swap test
generates each clip's body with a reference of another persona and reports how far the output's
mean expression moves toward that persona (``style_shift``: projection on the persona-centroid
difference, 0 = unmoved, 1 = fully moved; ``style_closer``: fraction of swaps closer to the new
persona's centroid than to the old one). ``amplitude`` is the generated expression's temporal
std over the truth's (1 = moves as much as the truth; a muted face is well below 1).

Every table carries a linear anchor scored with exactly the same protocol: a ridge regression
(:mod:`b2f.evaluation.ridge`) fit on the checkpoint's training clips, or on ``--fit-data DIR``.
"""

from __future__ import annotations

import csv
import functools
import logging
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
import torch

from b2f.evaluation.metrics import (
    amplitude_ratio,
    l2_error,
    motion_error,
    offset_error,
    std_difference,
    still_motion_error,
)
from b2f.evaluation.noise_floor import is_synthetic_world, noise_floor
from b2f.evaluation.ridge import RidgeAnchor, fit_ridge
from b2f.inference.face_generator import FaceGenerator
from b2f.mocap.beat2 import is_beat2_root
from b2f.training.dataset import ClipSet, load_clip_set
from contracts.face import EXPR_DIM
from contracts.files import atomic_open

log = logging.getLogger(__name__)


@dataclass
class EvalRow:
    """One checkpoint's results (means over clips)."""

    checkpoint: str
    variant: str
    clips: int
    l2_aligned: float
    l2_deranged: float
    l2_static: float
    std_aligned: float
    std_deranged: float
    std_static: float
    style_shift: float = float("nan")
    style_closer: float = float("nan")
    amplitude: float = float("nan")
    #: mean over clips of the generated expression's temporal std (mean over coefficients): how
    #: much the faces move, comparable across datasets (the oracle row has the rules' own face's)
    face_std: float = float("nan")
    #: mean share of the clips' body feature values beyond 4 sigma of the generator's training
    #: bodies (b2f.inference.ood; NaN when the generator carries no statistics)
    ood_share: float = float("nan")
    #: the aligned error split in two (b2f.evaluation.metrics): the clip's resting face (error of
    #: the clip means) and its motion (ℓ2 with each clip's own mean removed) ...
    l2_offset: float = float("nan")
    l2_motion: float = float("nan")
    #: ... beside the motion error of a face that does not move (the truth's own motion): a
    #: generator whose l2_motion is not below it moves no better than a still face
    l2_motion_still: float = float("nan")


def derangement(n: int, seed: int) -> np.ndarray:
    """A permutation of ``range(n)`` without fixed points (n >= 2), seeded."""
    if n < 2:
        raise ValueError("a derangement needs at least 2 clips")
    rng = np.random.default_rng(seed)
    while True:
        p = rng.permutation(n)
        if not np.any(p == np.arange(n)):
            return p


def clip_labels(data_dir: str | Path, clips: ClipSet) -> list[str | None]:
    """Persona/emotion label per clip from ``texts/emotion/<rel>.txt`` (first line), or None."""
    root = Path(data_dir)
    motion = root / "motion_data" / "smplx_322"
    out: list[str | None] = []
    for p in clips.paths:
        label = None
        if p is not None:
            try:
                rel = Path(p).resolve().relative_to(motion.resolve()).with_suffix(".txt")
                txt = root / "texts" / "emotion" / rel
                if txt.is_file():
                    label = txt.read_text().splitlines()[0].strip().lower() or None
            except (ValueError, IndexError):
                label = None
        out.append(label)
    return out


def _expr(x: np.ndarray) -> np.ndarray:
    return x[:, :EXPR_DIM]


class RidgeGenerator:
    """A :class:`RidgeAnchor` with the generator interface :func:`evaluate_checkpoint` uses."""

    variant = "ridge"

    def __init__(self, anchor: RidgeAnchor, face_mean: np.ndarray) -> None:
        self.anchor = anchor
        self.payload = {"extra": {"face_mean": np.asarray(face_mean, np.float32).tolist()}}

    def generate(self, body: np.ndarray, style: np.ndarray) -> np.ndarray:
        """Face ``(T, 53)`` for body features ``(T, 144)`` and a reference face ``(U, 53)``."""
        return self.anchor.predict(body, style)


def ridge_generator(fit: ClipSet) -> RidgeGenerator:
    """Fit the linear anchor on whole clips (features body input)."""
    return RidgeGenerator(fit_ridge(fit.bodies, fit.faces), np.concatenate(fit.faces).mean(0))


def anchor_fit_clips(ckpt_extra: dict, fit_data: str | Path | None,
                     data_dir: str | Path | list[str | Path] | None = None,
                     data_features: Callable[[], ClipSet] | None = None) -> tuple[ClipSet, str]:
    """The clips the anchor is fit on and a description: ``fit_data`` (all its clips) or the
    checkpoint's own training clips in its recorded data folder, or else in ``data_dir`` when that
    is a BEAT2 root holding every one of them (recording ids name the same recording anywhere;
    ``data_features`` returns ``data_dir``'s feature clips, so a caller that has them loads them once).

    Raises ``ValueError`` when none is available.
    """
    if fit_data is not None:
        shown = " + ".join(map(str, fit_data)) if isinstance(fit_data, list | tuple) else fit_data
        return load_clip_set(fit_data, "features"), f"ridge (fit on {shown})"
    data, names = ckpt_extra.get("data"), set(ckpt_extra.get("train_clips") or [])
    here = all(Path(d).is_dir() for d in data) if isinstance(data, list) else bool(data) and Path(data).is_dir()
    if data and names and here:
        clips = load_clip_set(data, "features")
        keep = [i for i, nm in enumerate(clips.names) if nm in names]
        if keep:
            return clips.subset(keep), f"ridge (fit on the checkpoint's {len(keep)} training clips)"
    if names and isinstance(data_dir, str | Path) and is_beat2_root(data_dir):
        clips = data_features() if data_features is not None else load_clip_set(data_dir, "features")
        keep = [i for i, nm in enumerate(clips.names) if nm in names]
        if len(keep) == len(names):
            return clips.subset(keep), f"ridge (fit on the checkpoint's {len(keep)} training recordings in {data_dir})"
    raise ValueError(f"the checkpoint's training data ({data or 'not recorded'}) is not here: "
                     "pass --fit-data DIR for the ridge anchor (or --no-anchor)")


def style_swap(gen: FaceGenerator, clips: ClipSet, labels: list[str | None], seed: int,
               aligned: list[np.ndarray]) -> tuple[float, float]:
    """Mean ``(style_shift, style_closer)`` over clips (NaN without two labelled personas)."""
    have = [i for i, lab in enumerate(labels) if lab is not None]
    personas = sorted({labels[i] for i in have})
    if len(personas) < 2:
        return float("nan"), float("nan")
    centroid = {p: np.mean([_expr(clips.faces[i]).mean(0) for i in have if labels[i] == p], axis=0)
                for p in personas}
    rng = np.random.default_rng(seed + 1)
    shifts, closer = [], []
    for i in have:
        others = [j for j in have if labels[j] != labels[i]]
        j = int(rng.choice(others))
        out = gen.generate(clips.bodies[i], clips.faces[j])
        d = centroid[labels[j]] - centroid[labels[i]]
        s_out, s_base = _expr(out).mean(0), _expr(aligned[i]).mean(0)
        shifts.append(float((s_out - s_base) @ d / (d @ d)))
        closer.append(float(np.linalg.norm(s_out - centroid[labels[j]]) < np.linalg.norm(s_out - centroid[labels[i]])))
    return float(np.mean(shifts)), float(np.mean(closer))


def evaluate_checkpoint(gen: FaceGenerator, clips: ClipSet, labels: list[str | None] | None = None,
                        seed: int = 0, name: str = "") -> EvalRow:
    """Evaluate one generator on whole clips (see module doc)."""
    torch.manual_seed(seed)
    perm = derangement(len(clips), seed)
    face_mean = gen.payload.get("extra", {}).get("face_mean")
    mean = np.asarray(face_mean, np.float32) if face_mean else np.concatenate(clips.faces).mean(0)
    m = {k: [] for k in ("l2a", "l2d", "l2s", "sda", "sdd", "sds", "amp", "fstd", "ood", "off", "mot", "still")}
    aligned = []
    for i in range(len(clips)):
        gt = clips.faces[i]
        out = gen.generate(clips.bodies[i], gt)
        aligned.append(out)
        other = clips.bodies[perm[i]]
        n = min(len(gt), len(other))
        out_d = gen.generate(other[:n], gt)
        static = np.repeat(mean[None], len(gt), axis=0)
        m["l2a"].append(l2_error(_expr(out), _expr(gt)))
        m["sda"].append(std_difference(_expr(out), _expr(gt)))
        m["l2d"].append(l2_error(_expr(out_d), _expr(gt[:n])))
        m["sdd"].append(std_difference(_expr(out_d), _expr(gt[:n])))
        m["l2s"].append(l2_error(_expr(static), _expr(gt)))
        m["sds"].append(std_difference(_expr(static), _expr(gt)))
        m["amp"].append(amplitude_ratio(_expr(out), _expr(gt)))
        m["fstd"].append(float(_expr(out).std(0).mean()))
        m["off"].append(offset_error(_expr(out), _expr(gt)))
        m["mot"].append(motion_error(_expr(out), _expr(gt)))
        m["still"].append(still_motion_error(_expr(gt)))
        report = gen.ood(clips.bodies[i]) if hasattr(gen, "ood") else None
        m["ood"].append(report.share if report is not None else float("nan"))
    shift, closer = style_swap(gen, clips, labels, seed, aligned) if labels else (float("nan"),) * 2
    v = {k: float(np.mean(x)) for k, x in m.items()}
    return EvalRow(name, gen.variant, len(clips), v["l2a"], v["l2d"], v["l2s"], v["sda"], v["sdd"], v["sds"],
                   shift, closer, v["amp"], v["fstd"], v["ood"], v["off"], v["mot"], v["still"])


def _cached_clips(cache: dict[str, ClipSet], data_dir: str | Path, kind: str) -> ClipSet:
    """``data_dir``'s clips with body input ``kind``, loaded once per ``cache``."""
    if kind not in cache:
        cache[kind] = load_clip_set(data_dir, kind)
    return cache[kind]


def evaluate(ckpts: list[str | Path | None], data_dir: str | Path, split: str = "auto",
             seed: int = 0, max_clips: int | None = None, anchor: bool = True,
             fit_data: str | Path | list[str | Path] | None = None) -> list[EvalRow]:
    """Evaluate checkpoints on the clips of ``data_dir``.

    ``split``: "all" clips, "heldout" (the checkpoint's held-out clip list; error if none) or
    "auto" (held-out clips when the checkpoint lists some present in ``data_dir``, else all).
    With ``anchor`` each checkpoint's row is followed by the ridge anchor's on the same clips
    (fit on ``fit_data``, else on the checkpoint's training clips; see :func:`anchor_fit_clips`);
    one anchor row per distinct fit and clip selection, and on a ``b2f synth`` world the world's
    noise floor (:func:`floor_row`).
    """
    rows = []
    cache: dict[str, ClipSet] = {}
    fits: dict[tuple, tuple[RidgeGenerator, str]] = {}  # one fit per distinct training set
    anchors_done: set[tuple] = set()
    features = functools.partial(_cached_clips, cache, data_dir, "features")  # the anchor's body features
    for ck in ckpts:
        gen = FaceGenerator.from_checkpoint(ck)
        extra = gen.payload.get("extra", {})
        clips = _cached_clips(cache, data_dir, gen.body_kind)
        held = set(extra.get("heldout_clips") or [])
        keep = list(range(len(clips)))
        if split != "all":
            sel = [i for i, nm in enumerate(clips.names) if nm in held]
            if sel:
                keep = sel
            elif split == "heldout":
                raise ValueError(f"{ck}: no held-out clips of this checkpoint are in {data_dir}")
        if max_clips:
            keep = keep[:max_clips]
        sub = clips.subset(keep)
        labels = clip_labels(data_dir, sub)
        rows.append(evaluate_checkpoint(gen, sub, labels, seed, str(ck) if ck else "default"))
        if anchor:
            source = (str(fit_data),) if fit_data is not None else (
                str(extra.get("data")), tuple(sorted(extra.get("train_clips") or [])))
            if source not in fits:
                fit, desc = anchor_fit_clips(extra, fit_data, data_dir, features)
                fits[source] = ridge_generator(fit), desc
            ridge, desc = fits[source]
            key = (source, tuple(sub.names))
            if key in anchors_done:
                continue
            anchors_done.add(key)
            feats = features()
            by_name = {nm: i for i, nm in enumerate(feats.names)}
            fsub = feats.subset([by_name[nm] for nm in sub.names])
            rows.append(evaluate_checkpoint(ridge, fsub, labels, seed, desc))
            if is_synthetic_world(data_dir) and ("floor", key[1]) not in anchors_done:
                anchors_done.add(("floor", key[1]))  # the floor depends on the clips only
                rows.append(floor_row(data_dir, fsub, seed))
    return rows


def floor_row(world_dir: str | Path, clips: ClipSet, seed: int = 0) -> EvalRow:
    """The synthetic world's noise floor on these clips as a table row (:mod:`b2f.evaluation.noise_floor`):
    ℓ2 aligned, ℓ2 deranged (the deranged clip's body reactions with the clip's own persona, under
    the same derangement as the checkpoints' rows), amplitude, face std and the offset/motion split
    of the oracle, the truth's own motion (``l2_motion_still``); the other columns are not defined
    for it (NaN)."""
    perm = derangement(len(clips), seed) if len(clips) >= 2 else None
    nf = noise_floor(world_dir, clips.names, clips.faces, perm)
    still = float(np.mean([still_motion_error(_expr(f)) for f in clips.faces]))
    nan = float("nan")
    return EvalRow("noise floor (oracle: body causes + persona, no blinks/noise)", "oracle", nf.clips,
                   nf.l2, nf.l2_deranged, nan, nan, nan, nan, nan, nan, nf.amplitude, nf.face_std,
                   nan, nf.l2_offset, nf.l2_motion, still)


def format_table(rows: list[EvalRow]) -> str:
    """Rows as an aligned text table."""
    cols = list(asdict(rows[0]).keys()) if rows else []
    cells = [[f"{v:.4f}" if isinstance(v, float) else str(v) for v in asdict(r).values()] for r in rows]
    widths = [max(len(c), *(len(x[k]) for x in cells)) for k, c in enumerate(cols)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(cols, widths, strict=True))]
    lines += ["  ".join(x.ljust(w) for x, w in zip(r, widths, strict=True)) for r in cells]
    return "\n".join(lines)


def write_csv(rows: list[EvalRow], path: str | Path) -> Path:
    """Write the table as CSV (one row per checkpoint), atomically."""
    with atomic_open(path, "w", encoding="utf-8", newline="") as fh:
        w = csv.DictWriter(fh, [f.name for f in fields(EvalRow)])
        w.writeheader()
        w.writerows(asdict(r) for r in rows)
    return Path(path)


def read_csv(path: str | Path) -> list[EvalRow]:
    """Read a table written by :func:`write_csv`."""
    types = {f.name: f.type for f in fields(EvalRow)}
    cast = {"str": str, "int": int, "float": float}
    with open(path, newline="", encoding="utf-8") as fh:
        return [EvalRow(**{k: cast[types[k]](v) for k, v in r.items()}) for r in csv.DictReader(fh)]

