"""Which source joint drives which SMPL-X body joint: built-in naming conventions and mapping TOMLs.

Built-in conventions (names compared case-insensitively, after dropping a namespace prefix such
as ``mixamorig:`` / ``mixamorig1:`` / ``Character1:`` or ``mixamorig_``):

* ``cmu`` -- CMU / cgspeed and most MotionBuilder exports: ``Hips, LowerBack, Spine, Spine1, Neck,
  Head, LeftShoulder, LeftArm, LeftForeArm, LeftHand, LeftUpLeg, LeftLeg, LeftFoot, LeftToeBase``
  (also Rokoko and Perception Neuron, which use the same limb names);
* ``bandai`` -- Bandai Namco Research Motiondataset: ``joint_Root`` above ``Hips``, ``Spine, Chest,
  Neck, Head, Shoulder_L, UpperArm_L, LowerArm_L, Hand_L, UpperLeg_L, LowerLeg_L, Foot_L, Toes_L``;
* ``mixamo`` -- Mixamo (``mixamorig:`` prefix): ``Hips, Spine, Spine1, Spine2, Neck, Head, LeftShoulder,
  LeftArm, LeftForeArm, LeftHand, LeftUpLeg, LeftLeg, LeftFoot, LeftToeBase``;
* ``secondlife`` -- Second Life / Poser / DAZ: ``hip, abdomen, chest, neck, head, lCollar, lShldr,
  lForeArm, lHand, lThigh, lShin, lFoot, lToe``;
* ``smplx`` -- the SMPL-X names themselves (what ``b2f export-faces --formats bvh`` writes).

A mapping TOML names the source joint of each SMPL-X body joint::

    base = "cmu"            # optional: start from a built-in map
    [joints]
    pelvis = "Root_M"
    left_hip = "Hip_L"      # ... SMPL-X name = source joint name

SMPL-X joints left out (or mapped to ``""``) are driven by nothing: they keep the identity local
rotation, so they follow their parent. The joints of :data:`REQUIRED` must be mapped.
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from pathlib import Path

from b2f.motion.skeleton import BODY_JOINT_NAMES

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

logger = logging.getLogger(__name__)

#: SMPL-X body joints a source must provide (the others may be missing)
REQUIRED: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
    "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
)  # fmt: skip

CONVENTIONS = ("cmu", "bandai", "mixamo", "secondlife", "smplx")


def sided(table: dict[str, tuple[str, ...]]) -> dict[str, tuple[str, ...]]:
    """Expand ``{"{s}_knee": ("{S}Leg",)}`` into both sides (``s`` left/right, ``S`` Left/Right,
    ``L`` L/R, ``l`` l/r)."""
    out: dict[str, tuple[str, ...]] = {}
    for key, names in table.items():
        if "{s}" not in key:
            out[key] = names
            continue
        for s, big, letter in (("left", "Left", "L"), ("right", "Right", "R")):
            fill = {"s": s, "S": big, "L": letter, "l": letter.lower()}
            out[key.format(**fill)] = tuple(n.format(**fill) for n in names)
    return out


#: convention -> SMPL-X body joint -> candidate source names (first present wins)
NAME_MAPS: dict[str, dict[str, tuple[str, ...]]] = {
    "cmu": sided({
        "pelvis": ("Hips", "Hip", "Pelvis"),
        "spine1": ("LowerBack", "Spine"),
        "spine2": ("Spine",),
        "spine3": ("Spine1", "Chest"),
        "neck": ("Neck",),
        "head": ("Head",),
        "{s}_hip": ("{S}UpLeg", "{S}Thigh"),
        "{s}_knee": ("{S}Leg", "{S}Shin"),
        "{s}_ankle": ("{S}Foot",),
        "{s}_foot": ("{S}ToeBase", "{S}Toe"),
        "{s}_collar": ("{S}Shoulder",),
        "{s}_shoulder": ("{S}Arm",),
        "{s}_elbow": ("{S}ForeArm",),
        "{s}_wrist": ("{S}Hand",),
    }),
    "mixamo": sided({
        "pelvis": ("Hips",),
        "spine1": ("Spine",),
        "spine2": ("Spine1",),
        "spine3": ("Spine2",),
        "neck": ("Neck",),
        "head": ("Head",),
        "{s}_hip": ("{S}UpLeg",),
        "{s}_knee": ("{S}Leg",),
        "{s}_ankle": ("{S}Foot",),
        "{s}_foot": ("{S}ToeBase",),
        "{s}_collar": ("{S}Shoulder",),
        "{s}_shoulder": ("{S}Arm",),
        "{s}_elbow": ("{S}ForeArm",),
        "{s}_wrist": ("{S}Hand",),
    }),
    "bandai": sided({
        "pelvis": ("Hips",),
        "spine1": ("Spine",),
        "spine3": ("Chest",),
        "neck": ("Neck",),
        "head": ("Head",),
        "{s}_hip": ("UpperLeg_{L}",),
        "{s}_knee": ("LowerLeg_{L}",),
        "{s}_ankle": ("Foot_{L}",),
        "{s}_foot": ("Toes_{L}",),
        "{s}_collar": ("Shoulder_{L}",),
        "{s}_shoulder": ("UpperArm_{L}",),
        "{s}_elbow": ("LowerArm_{L}",),
        "{s}_wrist": ("Hand_{L}",),
    }),
    "secondlife": sided({
        "pelvis": ("hip", "hips"),
        "spine1": ("abdomen", "abdomenLower"),
        "spine2": ("abdomen2", "abdomenUpper"),
        "spine3": ("chest", "chestUpper", "chestLower"),
        "neck": ("neck", "neckLower"),
        "head": ("head",),
        "{s}_hip": ("{l}Thigh", "{l}ThighBend"),
        "{s}_knee": ("{l}Shin",),
        "{s}_ankle": ("{l}Foot",),
        "{s}_foot": ("{l}Toe",),
        "{s}_collar": ("{l}Collar",),
        "{s}_shoulder": ("{l}Shldr", "{l}ShldrBend"),
        "{s}_elbow": ("{l}ForeArm", "{l}ForearmBend"),
        "{s}_wrist": ("{l}Hand",),
    }),
    "smplx": {name: (name,) for name in BODY_JOINT_NAMES},
}  # fmt: skip

_PREFIX = re.compile(r"^(?:.*[:|])|^mixamorig\d*_", re.IGNORECASE)


def normalize(name: str) -> str:
    """Joint name without a namespace prefix, lower case: ``mixamorig:LeftArm`` -> ``leftarm``."""
    return _PREFIX.sub("", name.strip()).lower()


@dataclass(frozen=True)
class JointMap:
    """SMPL-X body joint -> source joint index (``-1``: not driven).

    Attributes
    ----------
    convention : the convention's name, or the mapping file.
    source : ``(22,)`` source joint index per :data:`b2f.motion.skeleton.BODY_JOINT_NAMES` entry.
    """

    convention: str
    source: tuple[int, ...]

    def unmapped(self) -> list[str]:
        return [n for n, s in zip(BODY_JOINT_NAMES, self.source, strict=True) if s < 0]


def resolve_names(table: dict[str, tuple[str, ...]], names: list[str] | tuple[str, ...]) -> list[int]:
    """Per SMPL-X body joint, the index in ``names`` of its first candidate name in ``table``
    found there (compared after :func:`normalize`; one name drives one joint), or -1."""
    index = {}
    for i, n in enumerate(names):
        index.setdefault(normalize(n), i)
    out: list[int] = []
    for smplx_name in BODY_JOINT_NAMES:
        found = -1
        for cand in table.get(smplx_name, ()):
            i = index.get(normalize(cand), -1) if cand else -1
            if i >= 0 and i not in out:  # one source joint drives one SMPL-X joint
                found = i
                break
        out.append(found)
    return out


def _markers(names: list[str]) -> str | None:
    """A convention betrayed by a telltale name, if any."""
    norm = {normalize(n) for n in names}
    raw = " ".join(names).lower()
    if "mixamorig" in raw:
        return "mixamo"
    if "joint_root" in norm or {"upperleg_l", "hand_l"} <= norm:
        return "bandai"
    if {"lthigh", "lshldr"} <= norm or {"lthighbend", "lshldrbend"} <= norm:
        return "secondlife"
    if {"left_hip", "left_wrist", "pelvis"} <= norm:
        return "smplx"
    if "lowerback" in norm:
        return "cmu"
    if "spine2" in norm and "leftupleg" in norm:
        return "mixamo"
    return None


def load_mapping_toml(path: str | Path) -> dict[str, tuple[str, ...]]:
    """Read a mapping TOML (see the module docstring) into a candidate table."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such mapping file")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a valid TOML mapping ({exc})") from None
    unknown_keys = sorted(set(data) - {"base", "joints"})
    if unknown_keys:
        raise ValueError(f"{path}: unknown key(s) {', '.join(unknown_keys)} (expected 'base' and [joints])")
    table: dict[str, tuple[str, ...]] = {}
    base = data.get("base")
    if base is not None:
        if base not in NAME_MAPS:
            raise ValueError(f"{path}: base {base!r} is not one of {', '.join(CONVENTIONS)}")
        table.update(NAME_MAPS[base])
    joints = data.get("joints", {})
    if not isinstance(joints, dict):
        raise ValueError(f"{path}: [joints] must be a table of SMPL-X name = source joint name")
    for key, value in joints.items():
        if key not in BODY_JOINT_NAMES:
            raise ValueError(f"{path}: {key!r} is not an SMPL-X body joint ({', '.join(BODY_JOINT_NAMES)})")
        if not isinstance(value, str):
            raise ValueError(f"{path}: joint {key!r} must map to a source joint name (a string)")
        table[key] = (value,) if value else ()
    if not table:
        raise ValueError(f"{path}: the mapping names no joints")
    return table


def resolve_joint_map(names: list[str], skeleton: str = "auto", where: str = "<bvh>") -> JointMap:
    """Map a source hierarchy's joint ``names`` onto the 22 SMPL-X body joints.

    Parameters
    ----------
    names : source joint names (file order).
    skeleton : ``auto``, a convention of :data:`CONVENTIONS`, or a path to a mapping TOML.
    where : the source file, for error messages.

    Raises
    ------
    ValueError : unknown convention, or a required SMPL-X joint without a source joint (the message
        names the joint and the names looked for).
    """
    if skeleton == "auto":
        marked = _markers(names)
        if marked is not None:
            conv = marked
        else:  # the convention that maps most joints (required ones first)
            def score(c: str) -> tuple[int, int]:
                m = resolve_names(NAME_MAPS[c], names)
                return (sum(m[BODY_JOINT_NAMES.index(r)] >= 0 for r in REQUIRED), sum(s >= 0 for s in m))

            conv = max(CONVENTIONS, key=score)
        table = NAME_MAPS[conv]
        label = conv
    elif skeleton in NAME_MAPS:
        table, label = NAME_MAPS[skeleton], skeleton
    elif skeleton.lower().endswith(".toml"):
        table, label = load_mapping_toml(skeleton), str(skeleton)
    else:
        raise ValueError(f"unknown --skeleton {skeleton!r}: use auto, {', '.join(CONVENTIONS[:-1])} or a MAP.toml")
    source = resolve_names(table, names)
    for req in REQUIRED:
        if source[BODY_JOINT_NAMES.index(req)] < 0:
            looked = ", ".join(table.get(req, ())) or "nothing (not in the map)"
            raise ValueError(
                f"{where}: skeleton {label!r}: required SMPL-X joint {req!r} is unmapped "
                f"(looked for {looked}); pass --skeleton or a MAP.toml"
            )
    jm = JointMap(convention=label, source=tuple(source))
    if jm.unmapped():
        logger.info("%s: skeleton %s; SMPL-X joints without a source joint (follow their parent): %s",
                    where, label, ", ".join(jm.unmapped()))
    return jm
