"""What exactly each compared system is, for the manifest (``Manifest.systems``, docs/manifest.md).

One record per ``[systems.NAME]`` that a multi-system experiment shows (``misaligned:<system>``
sources included), with the fields of :data:`study.manifest.model.SYSTEM_RECORD_KEYS`: the kind,
the B2F checkpoint's sha256, the ARKit converter's sha256, the ridge anchor's world hash, where a
``truth`` face comes from and the system a misaligned one borrows from (``None`` where a field does
not apply). ``b2f analyze --manifest`` prints them beside the ranking.
"""

from __future__ import annotations

from typing import Any

from study.manifest.model import MISALIGNED_PREFIX, SYSTEM_RECORD_KEYS
from study.stimuli.config import StudyConfig
from study.stimuli.system_faces import SystemSource

#: ``face_source`` of a ``truth`` system: the clip file's own face (a Motion-X face, or a paired
#: capture's imported with its body); hashed per clip in ``Manifest.clips``; followed by how its
#: ARKit weights were made (:func:`truth_face_source`)
TRUTH_FROM_CLIP = "clip"


def truth_face_source(arkit_map_sha256: str = "") -> str:
    """A truth system's ``face_source``: the clip's face, and the exact inverse of ``[model]
    arkit_map`` (its sha256) or the converter (a stand-in for a captured FLAME face)."""
    if arkit_map_sha256:
        return f"{TRUTH_FROM_CLIP}; ARKit = exact inverse of [model] arkit_map sha256 {arkit_map_sha256}"
    return f"{TRUTH_FROM_CLIP}; ARKit = the converter (a stand-in for a captured FLAME face)"


def compared_systems(config: StudyConfig) -> list[str]:
    """The systems the multi-system experiments show, in first-use order (an appropriateness
    experiment shows each system's ``misaligned:<system>`` too)."""
    names: list[str] = []
    for exp in config.experiments:
        if exp.design == "pairwise":
            continue
        shown = list(exp.systems)
        if exp.design == "appropriateness":
            shown += [MISALIGNED_PREFIX + n for n in exp.systems]
        names += [n for n in shown if n not in names]
    return names


def system_record(name: str, config: StudyConfig, sources: dict[str, SystemSource],
                  converter_sha256: str, arkit_map_sha256: str = "") -> dict[str, Any]:
    """The provenance record of one system (every key of ``SYSTEM_RECORD_KEYS``); a truth system
    made with ``arkit_map_sha256``'s map uses no converter."""
    system = config.systems[name]
    record: dict[str, Any] = dict.fromkeys(SYSTEM_RECORD_KEYS)
    record["kind"] = system.kind
    record["converter_sha256"] = converter_sha256
    source = system.of if system.kind == "misaligned" else name
    origin = config.systems[source].kind
    if system.kind == "misaligned":
        record["of"] = source
    if origin == "checkpoint":
        record["checkpoint_sha256"] = sources[source].identity
    elif origin == "ridge":
        record["ridge_world_hash"] = sources[source].identity
    elif origin == "truth":
        record["face_source"] = truth_face_source(arkit_map_sha256)
        if arkit_map_sha256:
            record["converter_sha256"] = None
    return record


def system_records(config: StudyConfig, sources: dict[str, SystemSource],
                   converter_sha256: str, arkit_map_sha256: str = "") -> dict[str, dict[str, Any]] | None:
    """``Manifest.systems``: a record per compared system (``None`` for a study without
    multi-system experiments)."""
    names = compared_systems(config)
    if not names:
        return None
    return {n: system_record(n, config, sources, converter_sha256, arkit_map_sha256) for n in names}
