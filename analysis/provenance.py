"""Which exact systems a multi-system result compares: the manifest's ``systems`` records
(docs/manifest.md), read as JSON (the analysis never imports ``study``), one row per experiment
and system, printed by ``b2f analyze`` beside the ranking and written to ``systems.csv``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pandas as pd

#: the record fields shown (the manifest's ``systems.NAME`` keys, docs/manifest.md)
RECORD_FIELDS: tuple[str, ...] = ("kind", "checkpoint_sha256", "converter_sha256", "ridge_world_hash",
                                  "face_source", "of")
#: columns of ``systems.csv``
PROVENANCE_COLUMNS: tuple[str, ...] = ("experiment", "system", *RECORD_FIELDS)
#: hex digits of a hash on the console (``systems.csv`` has them whole)
SHORT = 12


def read_provenance(path: str | Path) -> dict[str, dict[str, Any]]:
    """``systems`` of a package's ``manifest.json`` (``path``: the file or its folder); ``{}`` for a
    package built before the records existed. Raises ``ValueError`` naming the file and the key."""
    path = Path(path)
    if path.is_dir():
        path = path / "manifest.json"
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no manifest") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not JSON: {exc}") from None
    raw = doc.get("systems", {})
    if not isinstance(raw, dict):
        raise ValueError(f"{path}: systems: expected an object, got {type(raw).__name__}")
    out = {}
    for name, rec in raw.items():
        if not isinstance(rec, dict) or not isinstance(rec.get("kind"), str):
            raise ValueError(f"{path}: systems.{name}: expected an object with a kind")
        bad = [k for k in RECORD_FIELDS if rec.get(k) is not None and not isinstance(rec[k], str)]
        if bad:
            raise ValueError(f"{path}: systems.{name}.{bad[0]}: expected a string or null")
        out[name] = {k: rec.get(k) for k in RECORD_FIELDS}
    return out


def provenance_table(systems: dict[str, tuple[str, ...]], records: dict[str, dict[str, Any]]) -> pd.DataFrame:
    """One row per multi-system experiment and system it compares (``systems``: experiment ->
    its systems, ``analysis.designs.Designs.systems``); a system without a record has empty fields."""
    rows = [{"experiment": exp, "system": name, **{k: records.get(name, {}).get(k) for k in RECORD_FIELDS}}
            for exp, names in systems.items() for name in names]
    table = pd.DataFrame(rows, columns=list(PROVENANCE_COLUMNS)).astype(object)
    return table.where(table.notna(), None)  # a field that does not apply is None, not NaN


def _short(value: Any) -> str:
    return "-" if value is None or pd.isna(value) else str(value)[:SHORT]


def format_provenance(table: pd.DataFrame) -> str:
    """The console lines: each system's kind and hashes (first :data:`SHORT` hex digits)."""
    if table.empty:
        return ""
    if table[list(RECORD_FIELDS)].isna().all().all():
        return "systems compared: the manifest records no provenance (a package built before it did)"
    lines = ["systems compared (checkpoint / converter sha256, ridge world hash; full values in systems.csv):"]
    for r in table.itertuples(index=False):
        extra = "".join(f", {key} {getattr(r, key)}" for key in ("face_source", "of")  # text, not hashes: whole
                        if _short(getattr(r, key)) != "-")
        lines.append(f"  {r.experiment} / {r.system}: {_short(r.kind)}, checkpoint {_short(r.checkpoint_sha256)}, "
                     f"converter {_short(r.converter_sha256)}, ridge world {_short(r.ridge_world_hash)}{extra}")
    return "\n".join(lines)
