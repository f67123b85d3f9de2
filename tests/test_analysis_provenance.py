"""``analysis.provenance``: the manifest's system records as the analysis reads them (issue 39);
the records a real build writes are tested in tests/test_study_build_systems.py."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from analysis.provenance import (
    PROVENANCE_COLUMNS,
    format_provenance,
    provenance_table,
    read_provenance,
)

CKPT, CONV, WORLD = "a" * 64, "c" * 64, "e" * 64
RECORDS = {
    "b2f": {"kind": "checkpoint", "checkpoint_sha256": CKPT, "converter_sha256": CONV,
            "ridge_world_hash": None, "face_source": None, "of": None, "later_field": "kept out"},
    "anchor": {"kind": "ridge", "checkpoint_sha256": None, "converter_sha256": CONV,
               "ridge_world_hash": WORLD, "face_source": None, "of": None},
}


def _manifest(tmp_path: Path, systems) -> Path:  # noqa: ANN001 - any JSON value
    path = tmp_path / "manifest.json"
    path.write_text(json.dumps({"format": 1, **({"systems": systems} if systems is not None else {})}))
    return path


def test_records_become_one_row_per_experiment_and_system(tmp_path):
    records = read_provenance(_manifest(tmp_path, RECORDS).parent)  # the folder works too
    table = provenance_table({"t": ("b2f", "anchor"), "a": ("anchor",)}, records)
    assert list(table.columns) == list(PROVENANCE_COLUMNS) and len(table) == 3
    assert table.iloc[0].to_dict() == {"experiment": "t", "system": "b2f", **{
        k: v for k, v in RECORDS["b2f"].items() if k != "later_field"}}
    text = format_provenance(table)
    assert "  t / b2f: checkpoint, checkpoint aaaaaaaaaaaa, converter cccccccccccc, ridge world -" in text
    assert "  a / anchor: ridge, checkpoint -, converter cccccccccccc, ridge world eeeeeeeeeeee" in text


def test_a_package_without_records_says_so(tmp_path):
    table = provenance_table({"t": ("b2f", "anchor")}, read_provenance(_manifest(tmp_path, None)))
    assert format_provenance(table) == ("systems compared: the manifest records no provenance "
                                        "(a package built before it did)")


@pytest.mark.parametrize(("systems", "key"), [([], "systems"), ({"b2f": {"kind": 3}}, "systems.b2f"),
                                              ({"b2f": {"kind": "ridge", "ridge_world_hash": 5}},
                                               "systems.b2f.ridge_world_hash")])
def test_malformed_records_are_one_line_errors_naming_file_and_key(tmp_path, systems, key):
    path = _manifest(tmp_path, systems)
    with pytest.raises(ValueError, match=rf"^{path}: {key}: ") as err:
        read_provenance(path)
    assert "\n" not in str(err.value)
