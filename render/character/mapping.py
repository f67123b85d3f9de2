"""Which character joint each SMPL-X body joint drives, and which morphs each ARKit name drives.

Skeletons are matched by name conventions (names compared case-insensitively after dropping a
namespace prefix such as ``mixamorig:``, as the BVH importer does, :func:`b2f.mocap.conventions.normalize`):

* ``vrm`` -- the VRM humanoid table of a ``.vrm`` file (authoritative when present);
* ``mixamo`` -- Mixamo with or without ``mixamorig:`` and Ready Player Me (the importer's table);
* ``vroid`` -- VRoid Studio bone names (``J_Bip_C_Hips``, ``J_Bip_L_UpperArm``, ...);
* ``cc`` -- Character Creator / ActorCore (``CC_Base_Hip``, ``CC_Base_L_Upperarm``, ...);
* ``unreal`` -- the Unreal mannequin (``pelvis``, ``spine_01``, ``upperarm_l``, ...);
* ``smplx`` -- the SMPL-X names themselves.

A mapping TOML handles anything else (``--mapping MAP.toml``; a file ``<character>.mapping.toml``
beside the character is picked up by itself)::

    base = "mixamo"             # optional: start from a convention
    [joints]                    # SMPL-X body joint = character joint
    pelvis = "Root_M"
    [eyes]                      # optional
    left = "Eye_L"
    right = "Eye_R"
    [morphs]                    # optional: ARKit name = morph target or VRM expression name
    jawOpen = "MouthOpen"

ARKit names are matched case-insensitively (also after a ``Mesh.`` / ``blendShape1.`` prefix)
against VRM expressions first, then morph target names; ``tongueOut`` is optional.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from b2f.arkit.names import ARKIT_NAMES, ARKIT_NAMES_52
from b2f.mocap.conventions import NAME_MAPS, REQUIRED, normalize, resolve_names, sided
from b2f.motion.skeleton import BODY_JOINT_NAMES
from render.character.model import Character

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib


#: SMPL-X body joint -> VRM humanoid bone
VRM_BONES: dict[str, tuple[str, ...]] = sided({
    "pelvis": ("hips",), "spine1": ("spine",), "spine2": ("chest",), "spine3": ("upperChest",),
    "neck": ("neck",), "head": ("head",), "{s}_hip": ("{s}UpperLeg",), "{s}_knee": ("{s}LowerLeg",),
    "{s}_ankle": ("{s}Foot",), "{s}_foot": ("{s}Toes",), "{s}_collar": ("{s}Shoulder",),
    "{s}_shoulder": ("{s}UpperArm",), "{s}_elbow": ("{s}LowerArm",), "{s}_wrist": ("{s}Hand",),
})  # fmt: skip

#: convention -> SMPL-X body joint -> candidate character joint names (first present wins)
CHARACTER_MAPS: dict[str, dict[str, tuple[str, ...]]] = {
    "mixamo": NAME_MAPS["mixamo"],
    "vroid": sided({
        "pelvis": ("J_Bip_C_Hips",), "spine1": ("J_Bip_C_Spine",), "spine2": ("J_Bip_C_Chest",),
        "spine3": ("J_Bip_C_UpperChest",), "neck": ("J_Bip_C_Neck",), "head": ("J_Bip_C_Head",),
        "{s}_hip": ("J_Bip_{L}_UpperLeg",), "{s}_knee": ("J_Bip_{L}_LowerLeg",), "{s}_ankle": ("J_Bip_{L}_Foot",),
        "{s}_foot": ("J_Bip_{L}_ToeBase",), "{s}_collar": ("J_Bip_{L}_Shoulder",),
        "{s}_shoulder": ("J_Bip_{L}_UpperArm",), "{s}_elbow": ("J_Bip_{L}_LowerArm",), "{s}_wrist": ("J_Bip_{L}_Hand",),
    }),
    "cc": sided({
        "pelvis": ("CC_Base_Hip",), "spine1": ("CC_Base_Waist",), "spine2": ("CC_Base_Spine01",),
        "spine3": ("CC_Base_Spine02",), "neck": ("CC_Base_NeckTwist01",), "head": ("CC_Base_Head",),
        "{s}_hip": ("CC_Base_{L}_Thigh",), "{s}_knee": ("CC_Base_{L}_Calf",), "{s}_ankle": ("CC_Base_{L}_Foot",),
        "{s}_foot": ("CC_Base_{L}_ToeBase",), "{s}_collar": ("CC_Base_{L}_Clavicle",),
        "{s}_shoulder": ("CC_Base_{L}_Upperarm",), "{s}_elbow": ("CC_Base_{L}_Forearm",), "{s}_wrist": ("CC_Base_{L}_Hand",),
    }),
    "unreal": sided({
        "pelvis": ("pelvis",), "spine1": ("spine_01",), "spine2": ("spine_02",), "spine3": ("spine_03", "spine_04"),
        "neck": ("neck_01",), "head": ("head",), "{s}_hip": ("thigh_{l}",), "{s}_knee": ("calf_{l}",),
        "{s}_ankle": ("foot_{l}",), "{s}_foot": ("ball_{l}",), "{s}_collar": ("clavicle_{l}",),
        "{s}_shoulder": ("upperarm_{l}",), "{s}_elbow": ("lowerarm_{l}",), "{s}_wrist": ("hand_{l}",),
    }),
    "smplx": NAME_MAPS["smplx"],
}  # fmt: skip

#: candidate eye joints (left, right) per convention, after the VRM humanoid's leftEye/rightEye
EYE_NAMES: tuple[tuple[str, str], ...] = (
    ("LeftEye", "RightEye"), ("J_Adj_L_FaceEye", "J_Adj_R_FaceEye"), ("CC_Base_L_Eye", "CC_Base_R_Eye"),
    ("eye_l", "eye_r"), ("FACIAL_L_Eye", "FACIAL_R_Eye"), ("left_eye_smplhf", "right_eye_smplhf"),
)  # fmt: skip

CONVENTIONS = ("vrm", *CHARACTER_MAPS)


@dataclass(frozen=True)
class SkeletonMap:
    """SMPL-X body joints -> character joints.

    Attributes
    ----------
    convention : how it was found (a convention name or the mapping file).
    joints : ``(22,)`` character joint index per :data:`BODY_JOINT_NAMES` entry (``-1``: none).
    eyes : ``(left, right)`` character eye joints (``-1``: none).
    """

    convention: str
    joints: tuple[int, ...]
    eyes: tuple[int, int] = (-1, -1)

    def named(self, character: Character) -> dict[str, str]:
        """SMPL-X joint name -> character joint name, mapped joints only."""
        return {n: character.joint_names[j] for n, j in zip(BODY_JOINT_NAMES, self.joints, strict=True) if j >= 0}


@dataclass
class MappingFile:
    """A parsed mapping TOML."""

    path: Path
    base: str | None
    joints: dict[str, str]
    eyes: dict[str, str]
    morphs: dict[str, str]


def default_mapping_path(character_path: str | Path) -> Path:
    """``<character>.mapping.toml`` beside the character file."""
    p = Path(character_path)
    return p.with_name(p.stem + ".mapping.toml")


def load_mapping(path: str | Path) -> MappingFile:
    """Read a mapping TOML (see the module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: mapping file not found")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a valid TOML mapping ({exc})") from None
    unknown = sorted(set(data) - {"base", "joints", "eyes", "morphs"})
    if unknown:
        raise ValueError(f"{path}: unknown key(s) {', '.join(unknown)} (expected base, [joints], [eyes], [morphs])")
    base = data.get("base")
    if base is not None and base not in CONVENTIONS:
        raise ValueError(f"{path}: base {base!r} is not one of {', '.join(CONVENTIONS)}")
    tables = {k: data.get(k, {}) for k in ("joints", "eyes", "morphs")}
    for key, table in tables.items():
        if not isinstance(table, dict) or not all(isinstance(v, str) for v in table.values()):
            raise ValueError(f"{path}: [{key}] must be a table of name = \"name\" strings")
    bad = sorted(set(tables["joints"]) - set(BODY_JOINT_NAMES))
    if bad:
        raise ValueError(f"{path}: [joints] {', '.join(bad)}: not SMPL-X body joints ({', '.join(BODY_JOINT_NAMES)})")
    bad = sorted(set(tables["eyes"]) - {"left", "right"})
    if bad:
        raise ValueError(f"{path}: [eyes] takes left and right, not {', '.join(bad)}")
    known = {n.lower() for n in ARKIT_NAMES_52}
    bad = sorted(k for k in tables["morphs"] if k.lower() not in known)
    if bad:
        raise ValueError(f"{path}: [morphs] {', '.join(bad)}: not ARKit blendshape names")
    return MappingFile(path, base, tables["joints"], tables["eyes"], tables["morphs"])


def _vrm_table(character: Character) -> dict[str, tuple[str, ...]]:
    if character.vrm is None:
        return {}
    node_joint = {n: i for i, n in enumerate(character.joint_nodes)}
    table = {}
    for smplx_name, bones in VRM_BONES.items():
        node = character.vrm.bones.get(bones[0])
        if node is not None and node in node_joint:
            table[smplx_name] = (character.joint_names[node_joint[node]],)
    return table


def _score(m: list[int]) -> tuple[int, int]:
    return sum(m[BODY_JOINT_NAMES.index(r)] >= 0 for r in REQUIRED), sum(j >= 0 for j in m)


def map_skeleton(character: Character, mapping: MappingFile | None = None) -> SkeletonMap:
    """Map the character's joints onto the 22 SMPL-X body joints (conventions, then the file).

    Raises ``ValueError`` naming the file, the SMPL-X joints still unmapped and what to write.
    """
    names = character.joint_names
    tables = {"vrm": _vrm_table(character), **CHARACTER_MAPS}
    if mapping is not None and mapping.base is not None:
        conv = mapping.base
    else:
        conv = max(tables, key=lambda c: _score(resolve_names(tables[c], names)))
    table = dict(tables[conv])
    label = conv
    if mapping is not None:
        missing_names = sorted(v for v in [*mapping.joints.values(), *mapping.eyes.values()]
                               if v and normalize(v) not in {normalize(n) for n in names})
        if missing_names:
            raise ValueError(f"{mapping.path}: joint(s) {', '.join(missing_names)} are not in {character.path.name}")
        table.update({k: ((v,) if v else ()) for k, v in mapping.joints.items()})
        label = str(mapping.path)
    joints = resolve_names(table, names)
    missing = [r for r in REQUIRED if joints[BODY_JOINT_NAMES.index(r)] < 0]
    if missing:
        raise ValueError(
            f"{character.path}: skeleton cannot be mapped ({label}): no joint for SMPL-X {', '.join(missing)}; "
            f"it needs {', '.join(REQUIRED)}; write a mapping TOML [joints] smplx_name = \"joint\" "
            f"(its joints: {', '.join(names[:12])}{', ...' if len(names) > 12 else ''})"
        )
    return SkeletonMap(convention=label, joints=tuple(joints), eyes=_eyes(character, mapping))


def _eyes(character: Character, mapping: MappingFile | None) -> tuple[int, int]:
    norm = {normalize(n): i for i, n in enumerate(character.joint_names)}
    if mapping is not None and mapping.eyes:
        return tuple(norm.get(normalize(mapping.eyes.get(s, "")), -1) for s in ("left", "right"))  # type: ignore[return-value]
    if character.vrm is not None:
        node_joint = {n: i for i, n in enumerate(character.joint_nodes)}
        pair = tuple(node_joint.get(character.vrm.bones.get(b, -1), -1) for b in ("leftEye", "rightEye"))
        if min(pair) >= 0:
            return pair  # type: ignore[return-value]
    for left, right in EYE_NAMES:
        pair = (norm.get(normalize(left), -1), norm.get(normalize(right), -1))
        if min(pair) >= 0:
            return pair
    return (-1, -1)


_SPLIT = re.compile(r"[.:|]")


def _key(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.lower())


@dataclass
class FaceMap:
    """ARKit weights -> morph weights.

    Attributes
    ----------
    matrix : ``(51, M)`` float32: ``morph_weights = arkit @ matrix``.
    found : ARKit names (of the 52) the character has, in :data:`ARKIT_NAMES_52` order.
    missing : ARKit names (of the 51 the toolkit drives) it lacks; ``tongueOut`` is optional.
    sources : ARKit name -> what drives it (``expression:NAME`` or ``morph:NAME``).
    """

    matrix: np.ndarray
    found: list[str]
    missing: list[str]
    sources: dict[str, str]


def map_face(character: Character, mapping: MappingFile | None = None) -> FaceMap:
    """Match the 52 ARKit names to the character's VRM expressions and morph targets."""
    by_morph: dict[str, list[int]] = {}
    for i, name in enumerate(character.morph_names):
        for key in {_key(name), _key(_SPLIT.split(name)[-1])}:
            by_morph.setdefault(key, []).append(i)
    by_expr = {_key(n): (n, binds) for n, binds in character.expressions.items()}
    overrides = {k.lower(): v for k, v in (mapping.morphs if mapping else {}).items()}
    matrix = np.zeros((len(ARKIT_NAMES), character.n_morphs), np.float32)
    found, sources = [], {}
    for name in ARKIT_NAMES_52:
        target = overrides.get(name.lower(), name)
        key = _key(target)
        binds: list[tuple[int, float]] = []
        if key in by_expr:
            binds, sources[name] = by_expr[key][1], f"expression:{by_expr[key][0]}"
        elif key in by_morph:
            ids = sorted(set(by_morph[key]))
            binds, sources[name] = [(i, 1.0) for i in ids], f"morph:{character.morph_names[ids[0]]}"
        elif target != name:
            where = mapping.path if mapping else character.path
            raise ValueError(f"{where}: [morphs] {name} = {target!r}: no such morph target or expression in {character.path.name}")
        if binds:
            found.append(name)
            if name in ARKIT_NAMES:
                for i, w in binds:
                    matrix[ARKIT_NAMES.index(name), i] += w
    missing = [n for n in ARKIT_NAMES if n not in found]
    return FaceMap(matrix=matrix, found=found, missing=missing, sources=sources)
