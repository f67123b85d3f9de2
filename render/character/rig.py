"""A character ready for a study: the loaded file, its skeleton and face maps, the skinner and
the head geometry the face close-up needs. Built once per process (:func:`load_rig`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from b2f.motion.skeleton import BODY_JOINT_NAMES
from contracts.files import sha256_file
from render.character.mapping import (
    FaceMap,
    MappingFile,
    SkeletonMap,
    default_mapping_path,
    load_mapping,
    map_face,
    map_skeleton,
)
from render.character.model import Character, load_character
from render.character.skinning import Skinner
from render.lod import reduced_parts

#: head height (metres, hair included) the default inset distance is made for
REFERENCE_HEAD_HEIGHT = 0.245


@dataclass
class CharacterRig:
    """A loaded character with its maps.

    Attributes
    ----------
    character, skeleton, face : the file and its SMPL-X / ARKit maps.
    mapping : the mapping TOML used, if any.
    key : content hash of the character file and its mapping (a study's stimulus key part).
    head_offset : rest-frame offset of the face centre from the head joint.
    head_height : rest-pose height of the head's vertices (hair included), metres.
    """

    character: Character
    skeleton: SkeletonMap
    face: FaceMap
    mapping: MappingFile | None
    key: str
    head_offset: np.ndarray
    head_height: float
    skinner: Skinner
    head_mask: np.ndarray | None = None  # (V,) vertices weighted over half to the head and its children
    _body_parts: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def head_joint(self) -> int:
        return self.skeleton.joints[BODY_JOINT_NAMES.index("head")]

    def body_view_parts(self, keep: float) -> list | None:
        """The material parts with about ``keep`` of their triangles for the full-body view
        (``render.lod``, reduced on the rest pose once per share), or ``None`` without parts."""
        parts = self.character.parts
        if not parts:
            return None
        if keep not in self._body_parts:
            self._body_parts[keep] = reduced_parts(parts, self.character.vertices, keep)
        return self._body_parts[keep]


def rig_key(path: str | Path, mapping: str | Path | None = None) -> str:
    """Content hash of a character file plus its mapping TOML (given, or found beside it)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: character file not found")
    mapping = Path(mapping) if mapping is not None else default_mapping_path(path)
    parts = [sha256_file(path)] + ([sha256_file(mapping)] if mapping.is_file() else [])
    return parts[0] if len(parts) == 1 else "+".join(parts)


def load_rig(path: str | Path, mapping: str | Path | None = None) -> CharacterRig:
    """Load ``path`` and map it (``mapping``: a TOML; default ``<character>.mapping.toml`` if present)."""
    character = load_character(path)
    m_path = Path(mapping) if mapping is not None else default_mapping_path(character.path)
    mfile = load_mapping(m_path) if (mapping is not None or m_path.is_file()) else None
    skel = map_skeleton(character, mfile)
    face = map_face(character, mfile)
    offset, height = _head_geometry(character, skel)
    return CharacterRig(character=character, skeleton=skel, face=face, mapping=mfile,
                        key=rig_key(character.path, m_path if mfile else None),
                        head_offset=offset, head_height=height, skinner=Skinner(character),
                        head_mask=_head_weight(character, skel) > 0.5)


def _head_weight(character: Character, skel: SkeletonMap) -> np.ndarray:
    """``(V,)`` skin weight of each vertex on the head joint and its descendants."""
    head = skel.joints[BODY_JOINT_NAMES.index("head")]
    parents = character.joint_parents
    below = {head}
    for j in range(len(parents)):
        if parents[j] in below:
            below.add(j)
    return np.asarray(character.weights[:, sorted(below)].sum(axis=1)).ravel()


def _head_geometry(character: Character, skel: SkeletonMap) -> tuple[np.ndarray, float]:
    """Face centre offset from the head joint (rest world frame) and the head's height."""
    head = skel.joints[BODY_JOINT_NAMES.index("head")]
    verts = character.vertices[_head_weight(character, skel) > 0.5]
    rest = character.joint_rest[head]
    if len(verts) < 8:
        return np.array([0.0, 0.09, 0.0]), REFERENCE_HEAD_HEIGHT
    height = float(np.ptp(verts[:, 1]))
    if min(skel.eyes) >= 0:
        mid = character.joint_rest[list(skel.eyes)].mean(axis=0)
        centre = mid - np.array([0.0, 0.12 * height, 0.0])
    else:
        centre = verts.mean(axis=0)
    return centre - rest, height
