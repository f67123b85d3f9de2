"""The stimulus audit of a built package: one row per stimulus pair with model-free measures of
both sides, and flags (``docs/audit.md``).

Python API::

    from study.audit import audit_package, write_audit
    table = audit_package("study_pkg")      # tidy DataFrame, one row per pair
    paths = write_audit("study_pkg")        # PKG/audit/audit.csv, audit.png, summary.md, audit.json
"""

from __future__ import annotations

import io
import json
import logging
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from contracts.arkit import ARKIT_DIM
from contracts.files import atomic_write_bytes, atomic_write_text
from render.conditions import step_indices
from render.config import RenderConfig
from study.audit import coupling as cp
from study.audit import motion
from study.audit.figure import audit_figure
from study.audit.flags import flag_row
from study.audit.onscreen import inset_motion_energy
from study.audit.ood import clip_ood, ood_line
from study.audit.settings import audit_config, render_config
from study.audit.summary import summary_markdown
from study.manifest.model import Manifest
from study.manifest.reader import load_manifest
from study.stimuli.config import AuditConfig
from study.stimuli.face_track import fit_face_length

log = logging.getLogger(__name__)

#: the columns of ``audit.csv``, in order (the first five are pinned: docs/audit.md)
COLUMNS: tuple[str, ...] = (
    "pair", "experiment", "kind", "clip", "indistinguishable", "method", "baseline",
    "face_clip_method", "face_clip_baseline",
    "face_std_method", "face_std_baseline", "face_std_difference", "face_distance",
    "mouth_std_method", "mouth_std_baseline",
    "coupling_method", "coupling_baseline", "coupling_difference",
    "coupling_pctl_method", "coupling_pctl_baseline", "coupling_null_median", "coupling_null_p95",
    "jerk_method", "jerk_baseline", "jerk_ratio",
    "screen_energy_method", "screen_energy_baseline", "screen_difference",
    "static_moves", "step_not_jerky", "screen_frozen", "flags",
)
SIDES_FILE = "faces/sides.json"
AUDIT_DIR = "audit"


@dataclass
class AuditInputs:
    """What the audit reads from a package."""

    root: Path
    manifest: Manifest
    pairs: dict[str, dict[str, dict[str, Any]]]
    config: AuditConfig
    render: RenderConfig
    bodies: dict[tuple[str, int], motion.Kinematics] = field(default_factory=dict)  # (body file, step hold) ->


def read_inputs(package: str | Path) -> AuditInputs:
    """The manifest, ``faces/sides.json`` and the settings of ``package``.

    Raises ``FileNotFoundError`` for a package built before the audit existed (no sides file).
    """
    root = Path(package)
    manifest = load_manifest(root)
    sides = root / SIDES_FILE
    if not sides.is_file():
        raise FileNotFoundError(f"{sides}: not found; rebuild the package with this toolkit "
                                "(b2f study build writes what the audit reads)")
    pairs = json.loads(sides.read_text())["pairs"]
    where = root / "manifest.json"
    return AuditInputs(root, manifest, pairs, audit_config(manifest.study_file, where),
                       render_config(manifest.study_file, where))


def _kinematics(inp: AuditInputs, side: dict[str, Any]) -> motion.Kinematics:
    key = (side["body"], int(side.get("step_hold") or 0))
    if key not in inp.bodies:
        with np.load(inp.root / "faces" / side["body"], allow_pickle=False) as z:
            ro, bp, tr = z["root_orient"], z["body_pose"], z["trans"]
        if key[1]:
            idx = step_indices(ro.shape[0], key[1])
            ro, bp, tr = ro[idx], bp[idx], tr[idx]
        inp.bodies[key] = motion.kinematics(ro, bp, tr)
    return inp.bodies[key]


def _arkit(inp: AuditInputs, side: dict[str, Any]) -> np.ndarray:
    n = int(side["frames"])
    if side.get("face") is None:
        return np.zeros((n, ARKIT_DIM), dtype=np.float32)
    with np.load(inp.root / "faces" / side["face"], allow_pickle=False) as z:
        return fit_face_length(z["arkit"].astype(np.float32), n)


def _screen(inp: AuditInputs, pair: str) -> tuple[float, float]:
    """On-screen inset energy ``(method, baseline)`` from the pair's video with the method on A."""
    stim = next(s for s in inp.manifest.stimuli if s.pair == pair and s.method_side == "A")
    return inset_motion_energy(inp.root / stim.file, inp.render)


def null_couplings(inp: AuditInputs, seed: int = 0) -> np.ndarray:
    """Coupling under random pairings of the package's bodies with faces generated from other
    clips (every body with a face made for it, see :func:`study.audit.coupling.null_distribution`)."""
    bodies, faces = {}, {}
    for sides in inp.pairs.values():
        for side in sides.values():
            clip = side.get("face_clip")
            if side["condition"] == "aligned" and clip not in faces:  # this body's own face
                faces[clip] = motion.face_signals(_arkit(inp, side))
                bodies[clip] = motion.body_signals(_kinematics(inp, side))
    return cp.null_distribution(bodies, faces, seed=seed)


def audit_package(package: str | Path, *, screen: bool = True, seed: int = 0) -> pd.DataFrame:
    """Audit every stimulus pair of a built package.

    Parameters
    ----------
    package : the package folder (``b2f study build --out``).
    screen : decode each pair's video for the on-screen inset motion energy (the slowest part).
    seed : draws of the random-pairing null when there are many clips.

    Returns
    -------
    DataFrame with :data:`COLUMNS`, one row per pair (main, catch and instructed pairs).
    """
    inp = read_inputs(package)
    null = null_couplings(inp, seed)
    median = float(np.median(null)) if null.size else float("nan")
    p95 = float(np.percentile(null, 95)) if null.size else float("nan")
    info = {s.pair: s for s in inp.manifest.stimuli}
    rows = []
    for pair, sides in sorted(inp.pairs.items()):
        stim = info[pair]
        row: dict[str, Any] = {"pair": pair, "experiment": stim.experiment or "", "kind": stim.kind,
                               "clip": stim.clip, "method": sides["method"]["condition"],
                               "baseline": sides["baseline"]["condition"]}
        faces = {}
        for name, side in sides.items():
            kin = _kinematics(inp, side)
            arkit = faces[name] = _arkit(inp, side)
            row[f"face_clip_{name}"] = side.get("face_clip") or ""
            row[f"face_std_{name}"] = motion.face_std(arkit)
            row[f"mouth_std_{name}"] = motion.mouth_std(arkit)
            row[f"coupling_{name}"] = cp.coupling(motion.body_signals(kin), motion.face_signals(arkit))
            row[f"coupling_pctl_{name}"] = cp.percentile_in(row[f"coupling_{name}"], null)
            row[f"jerk_{name}"] = motion.pose_jerk(kin)
        row["coupling_null_median"], row["coupling_null_p95"] = median, p95
        row["face_std_difference"] = row["face_std_method"] - row["face_std_baseline"]
        row["face_distance"] = motion.face_distance(faces["method"], faces["baseline"])
        row["coupling_difference"] = row["coupling_method"] - row["coupling_baseline"]
        row["jerk_ratio"] = (row["jerk_baseline"] / row["jerk_method"] if row["jerk_method"] > 0
                             else float("inf")) if row["baseline"] == "step" else float("nan")
        if screen:
            row["screen_energy_method"], row["screen_energy_baseline"] = _screen(inp, pair)
            row["screen_difference"] = row["screen_energy_method"] - row["screen_energy_baseline"]
        else:
            row["screen_energy_method"] = row["screen_energy_baseline"] = row["screen_difference"] = float("nan")
        row.update(flag_row(row, inp.config))
        rows.append(row)
    table = pd.DataFrame(rows, columns=list(COLUMNS))
    table.attrs["null"] = null
    table.attrs["config"] = asdict(inp.config)
    table.attrs["ood"] = clip_ood(inp.manifest)
    return table



def summary_line(table: pd.DataFrame) -> str:
    """One line: pairs, flags, and the couplings by condition against the random-pairing null."""
    main = table[table["kind"] == "main"]
    n_flag = int((table["flags"] != "").sum())
    counts = ", ".join(f"{name.replace('_', ' ')} {int(table[name].sum())}" for name in
                       ("indistinguishable", "static_moves", "step_not_jerky", "screen_frozen"))
    coup = {"aligned": main.loc[main["method"] == "aligned", "coupling_method"]}
    for cond in ("misaligned", "static"):
        coup[cond] = main.loc[main["baseline"] == cond, "coupling_baseline"]
    parts = [f"{c} {v.mean():.2f}" for c, v in coup.items() if len(v)]
    null = table.attrs.get("null", np.array([]))
    null_text = (f" (random pairings: median {np.median(null):.2f}, 95th percentile "
                 f"{np.percentile(null, 95):.2f}, n = {len(null)})") if len(null) else ""
    ood = ood_line(table.attrs.get("ood", {}))
    return (f"audit: {len(table)} pairs, {n_flag} flagged ({counts}); coupling "
            f"{' vs '.join(parts)}{null_text}" + (f"; WARNING: {ood}" if ood else ""))


def write_audit(package: str | Path, *, screen: bool = True, seed: int = 0,
                table: pd.DataFrame | None = None) -> dict[str, Path]:
    """Audit ``package`` and write ``PKG/audit/``: ``audit.csv``, ``audit.png`` (the figure),
    ``summary.md`` and ``audit.json`` (the summary line, the null distribution, the thresholds).

    Returns the written paths by name (``csv``, ``figure``, ``summary``, ``json``).
    """
    root = Path(package)
    table = audit_package(root, screen=screen, seed=seed) if table is None else table
    out = root / AUDIT_DIR
    csv = table.copy()
    for col in ("indistinguishable", "static_moves", "step_not_jerky", "screen_frozen"):
        csv[col] = csv[col].map({True: "true", False: "false"})
    paths = {"csv": out / "audit.csv", "figure": out / "audit.png", "summary": out / "summary.md",
             "json": out / "audit.json"}
    atomic_write_bytes(paths["csv"], csv.to_csv(index=False, lineterminator="\n", float_format="%.6g").encode())
    fig = audit_figure(table)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, metadata={"Software": None})
    atomic_write_bytes(paths["figure"], buf.getvalue())
    line = summary_line(table)
    atomic_write_text(paths["summary"], summary_markdown(table, line))
    null = table.attrs.get("null", np.array([]))
    atomic_write_text(paths["json"], json.dumps({"summary": line, "null": [round(float(v), 6) for v in null],
                                                 "thresholds": table.attrs.get("config", {})}, indent=1))
    log.info("%s", line)
    return paths


def read_audit_summary(package: str | Path) -> str | None:
    """The summary line of the package's last audit, or None when it was never audited."""
    path = Path(package) / AUDIT_DIR / "audit.json"
    if not path.is_file():
        return None
    return str(json.loads(path.read_text()).get("summary", ""))
