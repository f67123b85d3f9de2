"""ARKit -> character-rig shape-key name tables (data files in ``b2f/data/rig_maps/``).

A rig map is a CSV with a header ``arkit,target,weight`` (lines starting with ``#`` are
comments): one row per (ARKit shape, target shape key). An ARKit shape may drive several keys
(e.g. CC4's ``browInnerUp`` -> ``Brow_Raise_Inner_L`` and ``_R``); a key driven by several rows
gets the weighted sum. Shipped maps: ``cc4_extended`` (Character Creator 4 Extended profile) and
``cc3_actorcore`` (ActorCore / CC3+ "Expression Plus", ``A01..A52``). A user's file in the same
format can be passed by path.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from b2f.arkit.names import ARKIT_NAMES, ARKIT_NAMES_52

_INDEX_52 = {name: i for i, name in enumerate(ARKIT_NAMES_52)}


def rig_maps_dir() -> Path:
    """Folder of the shipped rig maps."""
    return Path(__file__).resolve().parents[1] / "data" / "rig_maps"


def available_rig_maps() -> list[str]:
    """Names of the shipped rig maps (file stems)."""
    return sorted(p.stem for p in rig_maps_dir().glob("*.csv"))


@dataclass(frozen=True)
class RigMap:
    """A parsed rig map.

    Attributes
    ----------
    name : the map's name (file stem).
    rows : ``(arkit name, target name, weight)`` in file order.
    """

    name: str
    rows: tuple[tuple[str, str, float], ...]

    @property
    def targets(self) -> tuple[str, ...]:
        """Target shape keys in order of first appearance."""
        return tuple(dict.fromkeys(t for _, t, _ in self.rows))

    def matrix(self) -> np.ndarray:
        """``(52, K)`` float32 matrix with ``targets = arkit52 @ M``."""
        index = {t: k for k, t in enumerate(self.targets)}
        m = np.zeros((len(ARKIT_NAMES_52), len(index)), dtype=np.float32)
        for src, dst, w in self.rows:
            m[_INDEX_52[src], index[dst]] += w
        return m

    def apply(self, arkit: np.ndarray, clamp: bool = True) -> np.ndarray:
        """ARKit weights ``(T, 51)`` (converter order) or ``(T, 52)`` (with ``tongueOut``) ->
        target key values ``(T, K)`` in :attr:`targets` order, clamped to [0, 1] by default."""
        arkit = np.asarray(arkit, dtype=np.float32)
        if arkit.ndim != 2 or arkit.shape[1] not in (len(ARKIT_NAMES), len(ARKIT_NAMES_52)):
            raise ValueError(f"ARKit weights must be (T, 51) or (T, 52), got {arkit.shape}")
        if arkit.shape[1] == len(ARKIT_NAMES):
            arkit = np.concatenate([arkit, np.zeros((arkit.shape[0], 1), np.float32)], axis=1)
        out = arkit @ self.matrix()  # (T, K)
        return np.clip(out, 0.0, 1.0) if clamp else out


def load_rig_map(name_or_path: str | Path) -> RigMap:
    """Load a shipped rig map by name (see :func:`available_rig_maps`) or a CSV file by path.

    Raises
    ------
    FileNotFoundError : unknown name / missing file.
    ValueError : bad header, unknown ARKit name, bad weight, duplicate row; names the file and line.
    """
    path = Path(name_or_path)
    if not path.suffix:
        shipped = rig_maps_dir() / f"{name_or_path}.csv"
        if not shipped.is_file():
            raise FileNotFoundError(f"unknown rig map {str(name_or_path)!r}; shipped: {', '.join(available_rig_maps())}")
        path = shipped
    if not path.is_file():
        raise FileNotFoundError(f"{path}: rig map not found")
    with path.open(newline="", encoding="utf-8") as fh:
        lines = [(n, line) for n, line in enumerate(fh, 1) if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise ValueError(f"{path}: empty rig map")
    header = [h.strip() for h in next(csv.reader([lines[0][1]]))]
    if header[:2] != ["arkit", "target"] or (len(header) > 2 and header[2] != "weight"):
        raise ValueError(f"{path}:{lines[0][0]}: header must be 'arkit,target[,weight]', got {','.join(header)}")
    rows: list[tuple[str, str, float]] = []
    seen: set[tuple[str, str]] = set()
    for lineno, line in lines[1:]:
        rec = [c.strip() for c in next(csv.reader([line]))]
        if len(rec) < 2 or not rec[0] or not rec[1]:
            raise ValueError(f"{path}:{lineno}: expected 'arkit,target[,weight]'")
        src, dst = rec[0], rec[1]
        if src not in _INDEX_52:
            raise ValueError(f"{path}:{lineno}: unknown ARKit shape {src!r}")
        try:
            weight = float(rec[2]) if len(rec) > 2 and rec[2] else 1.0
        except ValueError:
            raise ValueError(f"{path}:{lineno}: weight {rec[2]!r} is not a number") from None
        if not np.isfinite(weight):
            raise ValueError(f"{path}:{lineno}: weight must be finite")
        if (src, dst) in seen:
            raise ValueError(f"{path}:{lineno}: duplicate row {src} -> {dst}")
        seen.add((src, dst))
        rows.append((src, dst, weight))
    return RigMap(name=path.stem, rows=tuple(rows))
