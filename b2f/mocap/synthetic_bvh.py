"""Synthetic mocap in the common BVH conventions, for tests, docs and benchmarks (imported by
``tests/``, ``bench/`` and ``scripts/``; numpy and scipy only).

:func:`make_bvh` writes a walking-and-waving actor (proportions unlike SMPL-X's) as BVH in a
chosen naming convention, rest pose (T-pose, A-pose, arms forward), unit, up axis and frame rate,
and returns, beside the text, the actor's own world joint positions computed by this module's
forward kinematics (independent of the importer). The motion is defined as world-space bone
rotations of a canonical T-posed actor (y up, facing +z, the actor's left on +x, metres); each
rest pose gets the channel values that produce the same world pose.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

#: canonical actor: semantic joint -> (parent, offset in metres, T-pose, y up, facing +z)
_ACTOR: tuple[tuple[str, str | None, tuple[float, float, float]], ...] = (
    ("pelvis", None, (0.0, 0.97, 0.0)),
    ("spine1", "pelvis", (0.0, 0.10, -0.01)),
    ("spine2", "spine1", (0.0, 0.13, 0.0)),
    ("spine3", "spine2", (0.0, 0.13, 0.01)),
    ("neck", "spine3", (0.0, 0.17, -0.01)),
    ("neck1", "neck", (0.0, 0.05, 0.01)),
    ("head", "neck1", (0.0, 0.07, 0.01)),
    ("left_hipjoint", "pelvis", (0.0, 0.0, 0.0)),
    ("left_hip", "left_hipjoint", (0.095, -0.07, 0.0)),
    ("left_knee", "left_hip", (0.0, -0.44, 0.0)),
    ("left_ankle", "left_knee", (0.0, -0.43, -0.02)),
    ("left_foot", "left_ankle", (0.0, -0.05, 0.14)),
    ("right_hipjoint", "pelvis", (0.0, 0.0, 0.0)),
    ("right_hip", "right_hipjoint", (-0.095, -0.07, 0.0)),
    ("right_knee", "right_hip", (0.0, -0.44, 0.0)),
    ("right_ankle", "right_knee", (0.0, -0.43, -0.02)),
    ("right_foot", "right_ankle", (0.0, -0.05, 0.14)),
    ("left_collar", "spine3", (0.03, 0.13, 0.0)),
    ("left_shoulder", "left_collar", (0.15, 0.0, 0.0)),
    ("left_elbow", "left_shoulder", (0.30, 0.0, 0.0)),
    ("left_wrist", "left_elbow", (0.27, 0.0, 0.0)),
    ("right_collar", "spine3", (-0.03, 0.13, 0.0)),
    ("right_shoulder", "right_collar", (-0.15, 0.0, 0.0)),
    ("right_elbow", "right_shoulder", (-0.30, 0.0, 0.0)),
    ("right_wrist", "right_elbow", (-0.27, 0.0, 0.0)),
)  # fmt: skip
_END_SITES = {"head": (0.0, 0.18, 0.02), "left_foot": (0.0, 0.0, 0.05), "right_foot": (0.0, 0.0, 0.05),
              "left_wrist": (0.17, 0.0, 0.0), "right_wrist": (-0.17, 0.0, 0.0)}  # fmt: skip

#: convention -> semantic joint -> name in the file (None: the joint is not in that skeleton)
_NAMES: dict[str, dict[str, str | None]] = {
    "cmu": {"pelvis": "Hips", "spine1": "LowerBack", "spine2": "Spine", "spine3": "Spine1", "neck": "Neck",
            "neck1": "Neck1", "head": "Head", "hipjoint": "{L}HipJoint", "hip": "{S}UpLeg", "knee": "{S}Leg",
            "ankle": "{S}Foot", "foot": "{S}ToeBase", "collar": "{S}Shoulder", "shoulder": "{S}Arm",
            "elbow": "{S}ForeArm", "wrist": "{S}Hand"},
    "mixamo": {"pelvis": "mixamorig:Hips", "spine1": "mixamorig:Spine", "spine2": "mixamorig:Spine1",
               "spine3": "mixamorig:Spine2", "neck": "mixamorig:Neck", "neck1": None, "head": "mixamorig:Head",
               "hipjoint": None, "hip": "mixamorig:{S}UpLeg", "knee": "mixamorig:{S}Leg",
               "ankle": "mixamorig:{S}Foot", "foot": "mixamorig:{S}ToeBase", "collar": "mixamorig:{S}Shoulder",
               "shoulder": "mixamorig:{S}Arm", "elbow": "mixamorig:{S}ForeArm", "wrist": "mixamorig:{S}Hand"},
    "bandai": {"pelvis": "Hips", "spine1": "Spine", "spine2": None, "spine3": "Chest", "neck": "Neck",
               "neck1": None, "head": "Head", "hipjoint": None, "hip": "UpperLeg_{L}", "knee": "LowerLeg_{L}",
               "ankle": "Foot_{L}", "foot": "Toes_{L}", "collar": "Shoulder_{L}", "shoulder": "UpperArm_{L}",
               "elbow": "LowerArm_{L}", "wrist": "Hand_{L}"},
    "secondlife": {"pelvis": "hip", "spine1": "abdomen", "spine2": None, "spine3": "chest", "neck": "neck",
                   "neck1": None, "head": "head", "hipjoint": None, "hip": "{l}Thigh", "knee": "{l}Shin",
                   "ankle": "{l}Foot", "foot": None, "collar": "{l}Collar", "shoulder": "{l}Shldr",
                   "elbow": "{l}ForeArm", "wrist": "{l}Hand"},
    "custom": {"pelvis": "Root_M", "spine1": "Spine1_M", "spine2": None, "spine3": "Chest_M", "neck": "Neck_M",
               "neck1": None, "head": "Head_M", "hipjoint": None, "hip": "Hip_{L}", "knee": "Knee_{L}",
               "ankle": "Ankle_{L}", "foot": "Toes_{L}", "collar": "Scapula_{L}", "shoulder": "Shoulder_{L}",
               "elbow": "Elbow_{L}", "wrist": "Wrist_{L}"},
}  # fmt: skip
#: the mapping TOML of the ``custom`` convention
CUSTOM_MAP_TOML = "\n".join(
    ["[joints]"]
    + [f'{s}_{k} = "{v.format(L=s[0].upper())}"' for s in ("left", "right") for k, v in _NAMES["custom"].items()
       if v and "{" in v]
    + [f'{k} = "{v}"' for k, v in _NAMES["custom"].items() if v and "{" not in v]
) + "\n"  # fmt: skip
#: joints whose channels are written in another order than the rest (exercises any order)
_ORDERS = ("Zrotation Xrotation Yrotation", "Zrotation Yrotation Xrotation", "Xrotation Yrotation Zrotation",
           "Yrotation Zrotation Xrotation")  # fmt: skip
UNIT_SCALE = {"m": 1.0, "cm": 100.0, "inch": 1.0 / 0.0254, "cgspeed": 0.45 / 0.0254}
#: the points the tests compare (semantic names = SMPL-X names)
COMPARE_JOINTS = ("pelvis", "head", "left_wrist", "right_wrist", "left_ankle", "right_ankle")


@dataclass
class SyntheticBvh:
    """A written synthetic BVH and its ground truth.

    Attributes
    ----------
    text : the BVH text.
    positions : ``(N, len(COMPARE_JOINTS), 3)`` world positions of :data:`COMPARE_JOINTS` per file
        frame (metres, y up; the leading rest frame excluded).
    height : the actor's height measure (rest, head above ankles), metres.
    fps : the file's frame rate.
    joints : every canonical joint's world positions ``(N, 3)`` (as ``positions``), also those
        the convention lacks (a toeless rig's toe).
    """

    text: str
    positions: np.ndarray
    height: float
    fps: float
    joints: dict[str, np.ndarray] = field(default_factory=dict)


def _name(conv: str, joint: str) -> str | None:
    if joint.startswith(("left_", "right_")):
        side, key = joint.split("_", 1)
        pattern = _NAMES[conv].get(key)
        if pattern is None:
            return None
        big = side.capitalize()
        return pattern.format(S=big, L=big[0], l=big[0].lower())
    return _NAMES[conv].get(joint)


def _motion(n: int, fps: float, seed: int) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Local rotations (axis-angle ``(N, 3)`` per semantic joint, canonical T-pose) and the root
    position ``(N, 3)``: walking forward, swinging the left arm, waving the right."""
    t = np.arange(n) / fps
    w = 2 * np.pi * 0.9  # step frequency
    rng = np.random.default_rng(seed)
    rot = {j: np.zeros((n, 3)) for j, _, _ in _ACTOR}
    for side, ph in (("left", 0.0), ("right", np.pi)):
        rot[f"{side}_hip"][:, 0] = -0.45 * np.sin(w * t + ph)
        rot[f"{side}_knee"][:, 0] = 0.35 + 0.45 * np.maximum(np.sin(w * t + ph + 1.2), 0)
        rot[f"{side}_ankle"][:, 0] = -0.2 * np.sin(w * t + ph)
    rot["left_shoulder"][:, 2] = -1.25
    rot["left_shoulder"][:, 0] = 0.35 * np.sin(w * t + np.pi)
    rot["left_elbow"][:, 1] = 0.3
    rot["right_shoulder"][:, 2] = -0.5 + 0.1 * np.sin(2 * np.pi * 0.5 * t)  # raised
    rot["right_elbow"][:, 2] = -1.1 + 0.5 * np.sin(2 * np.pi * 1.5 * t)  # waving
    rot["spine2"][:, 1] = 0.12 * np.sin(w * t)
    rot["head"][:, 0] = 0.15 * np.sin(2 * np.pi * 0.4 * t)
    rot["neck"][:, 1] = 0.3 * np.sin(2 * np.pi * 0.25 * t)
    rot["pelvis"][:, 1] = 0.3 * np.sin(2 * np.pi * 0.1 * t)  # heading drifts
    for j in rot:  # a little smooth, seeded noise on every joint
        phase = rng.uniform(0, 2 * np.pi, 3)
        freq = rng.uniform(0.2, 1.2, 3)
        rot[j] += 0.08 * np.sin(2 * np.pi * freq * t[:, None] + phase)
    root = np.zeros((n, 3))
    root[:, 2] = 1.1 * t
    root[:, 1] = 0.97 + 0.02 * np.sin(2 * w * t)
    root[:, 0] = 0.1 * np.sin(2 * np.pi * 0.1 * t)
    return rot, root


def _with_calibration_frame(rot: dict[str, np.ndarray], root: np.ndarray,
                            pose: str) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """``rot``, ``root`` with a leading frame of the actor standing in a T-pose (``"tpose"``) or
    A-pose (``"apose"``, arms 45 degrees down), the pelvis turned 17 degrees."""
    if pose not in ("tpose", "apose"):
        raise ValueError(f"unknown calibration pose {pose!r}")
    first = {j: np.zeros((1, 3)) for j in rot}
    first["pelvis"][0, 1] = np.radians(17.0)
    if pose == "apose":
        first["left_shoulder"][0, 2], first["right_shoulder"][0, 2] = -np.pi / 4, np.pi / 4
    return {j: np.vstack([first[j], r]) for j, r in rot.items()}, np.vstack([root[:1], root])


def _rest_bend(joint: str, rest: str) -> np.ndarray:
    """Rotation ``B`` taking the canonical T-pose bone of ``joint`` to the file's rest bone."""
    if not joint.endswith(("_collar", "_shoulder", "_elbow", "_wrist")):
        return np.eye(3)
    sign = 1.0 if joint.startswith("left") else -1.0
    if rest == "tpose":
        return np.eye(3)
    if rest == "apose":  # arms 45 degrees down
        return Rotation.from_rotvec([0.0, 0.0, -sign * np.pi / 4]).as_matrix()
    if rest == "forward":  # arm bones along +z
        return Rotation.from_rotvec([0.0, -sign * np.pi / 2, 0.0]).as_matrix()
    raise ValueError(f"unknown rest pose {rest!r}")


@dataclass
class _FileSkeleton:
    """The file's skeleton and motion in canonical terms: the joints the convention has, their
    parents in the file, rest positions and bends, world rotations relative to rest, positions."""

    convention: str
    present: list[str]
    fparent: dict[str, str | None]
    rpos: dict[str, np.ndarray]
    bend: dict[str, np.ndarray]
    g: dict[str, np.ndarray]
    pos: dict[str, np.ndarray]
    u: np.ndarray
    scale: float


def make_bvh(
    convention: str = "cmu",
    rest: str = "tpose",
    units: str = "cm",
    up: str = "y",
    fps: float = 30.0,
    seconds: float = 2.0,
    rest_frame: bool = False,
    calibration: str = "",
    yaw: float = 0.0,
    seed: int = 0,
) -> SyntheticBvh:
    """A synthetic BVH (see the module docstring).

    Parameters
    ----------
    convention : ``cmu``, ``mixamo``, ``bandai``, ``secondlife`` or ``custom`` (see
        :data:`CUSTOM_MAP_TOML`).
    rest : the file's rest pose: ``tpose``, ``apose`` or ``forward`` (arms along +z).
    units : ``m``, ``cm`` or ``inch``. up : ``y`` or ``z``. fps : frame rate.
    rest_frame : write a leading all-zero calibration frame.
    calibration : ``"tpose"`` or ``"apose"``: open with one frame in which the actor stands in that
        pose with the pelvis turned 17 degrees (CMU-style: its rotations are not zero).
    yaw : the actor's facing (radians about the vertical).
    """
    n = int(round(seconds * fps)) + 1
    sk, tpos = _file_skeleton(convention, rest, units, up, n, fps, seed, yaw, calibration)
    n += int(bool(calibration))
    lines = ["HIERARCHY"]
    order: list[str] = []
    if convention == "bandai":  # Bandai-style: a joint_Root above the hips
        _emit(sk, lines, order, None, 0, np.zeros(3), "joint_Root", 0)
    else:
        _emit(sk, lines, order, sk.present[0], 0, np.zeros(3), _name(convention, sk.present[0]), 0)
    ch_order = {}
    for line in lines:  # channel order per emitted joint, for writing values
        if "CHANNELS" in line:
            ch_order[len(ch_order)] = line.split()[2:]
    frames_arr = np.array([_frame_values(sk, order, ch_order, i) for i in range(n)])
    if rest_frame:  # a leading calibration frame: every rotation zero, positions kept
        chans = [c for k in range(len(order)) for c in ch_order[k]]
        zero = frames_arr[0].copy()
        zero[[i for i, c in enumerate(chans) if c.endswith("rotation")]] = 0.0
        frames_arr = np.vstack([zero, frames_arr])
    lines += ["MOTION", f"Frames: {len(frames_arr)}", f"Frame Time: {1.0 / fps:.7f}"]
    lines += [" ".join(f"{v:.6f}" for v in row) for row in frames_arr]
    positions = np.stack([sk.pos[j] for j in COMPARE_JOINTS], axis=1)[int(bool(calibration)):]
    height = float(tpos["head"][1] - tpos["left_ankle"][1])
    joints = {j: p[int(bool(calibration)):] for j, p in sk.pos.items()}
    return SyntheticBvh(text="\n".join(lines) + "\n", positions=positions, height=height, fps=fps, joints=joints)


def _file_skeleton(convention: str, rest: str, units: str, up: str, n: int, fps: float, seed: int,
                   yaw: float, calibration: str = "") -> tuple[_FileSkeleton, dict[str, np.ndarray]]:
    """The file's skeleton and motion, and the canonical T-pose positions."""
    names = [j for j, _, _ in _ACTOR]
    parent = {j: p for j, p, _ in _ACTOR}
    offset = {j: np.array(o) for j, _, o in _ACTOR}
    rot_aa, root = _motion(n, fps, seed)
    if calibration:
        rot_aa, root = _with_calibration_frame(rot_aa, root, calibration)
    for j in names:  # a joint the file lacks cannot rotate (it is merged into its parent)
        if _name(convention, j) is None:
            rot_aa[j][:] = 0.0
    yaw_m = Rotation.from_rotvec([0.0, yaw, 0.0]).as_matrix()
    # canonical world rotations and positions (y up)
    world: dict[str, np.ndarray] = {}
    pos: dict[str, np.ndarray] = {}
    for j in names:
        local = Rotation.from_rotvec(rot_aa[j]).as_matrix()
        p = parent[j]
        if p is None:
            world[j] = yaw_m @ local
            pos[j] = root @ yaw_m.T
        else:
            world[j] = world[p] @ local
            pos[j] = pos[p] + np.einsum("nab,b->na", world[p], offset[j])
    # the file's skeleton: joints present in the convention (others are merged into the parent)
    present = [j for j in names if _name(convention, j) is not None]
    fparent: dict[str, str | None] = {}
    for j in present:
        p = parent[j]
        while p is not None and p not in present:
            p = parent[p]
        fparent[j] = p
    # rest offsets in the file: the canonical T-pose offsets, arms bent into the rest pose
    tpos: dict[str, np.ndarray] = {}
    for j in names:
        tpos[j] = offset[j] if parent[j] is None else tpos[parent[j]] + offset[j]
    bend = {j: _rest_bend(j, rest) for j in present}
    rpos: dict[str, np.ndarray] = {}
    for j in present:  # rest position = parent's rest position + bent canonical bone
        p = fparent[j]
        rpos[j] = tpos[j] if p is None else rpos[p] + bend[p] @ (tpos[j] - tpos[p])
    # source world rotation relative to rest: G_j = W_j B_j^T (so G_j B_j c = W_j c)
    g = {j: world[j] @ bend[j].T for j in present}
    u = np.eye(3) if up == "y" else np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])  # y-up -> file axes
    sk = _FileSkeleton(convention, present, fparent, rpos, bend, g, pos, u, UNIT_SCALE[units])
    return sk, tpos


def _emit(sk: _FileSkeleton, lines: list[str], order: list[str], j: str | None, depth: int,
          off: np.ndarray, name: str, k: int) -> None:
    """The HIERARCHY lines of joint ``j`` (``None``: a joint_Root above the hips) and its subtree."""
    pad = "\t" * depth
    lines.append(f"{pad}{'ROOT' if depth == 0 else 'JOINT'} {name}")
    lines.append(f"{pad}{{")
    o = sk.scale * (sk.u @ off)
    lines.append(f"{pad}\tOFFSET {o[0]:.6f} {o[1]:.6f} {o[2]:.6f}")
    rot_ch = _ORDERS[k % len(_ORDERS)] if j is not None else _ORDERS[0]
    if depth == 0 or sk.convention == "bandai":  # Bandai-style: 6 channels on every joint
        lines.append(f"{pad}\tCHANNELS 6 Xposition Yposition Zposition {rot_ch}")
    else:
        lines.append(f"{pad}\tCHANNELS 3 {rot_ch}")
    order.append(j if j is not None else "__root__")
    children = [c for c in sk.present if sk.fparent[c] == j] if j is not None else [sk.present[0]]
    for c in children:
        _emit(sk, lines, order, c, depth + 1, sk.rpos[c] - sk.rpos[j] if j is not None else sk.rpos[c],
              _name(sk.convention, c), len(order))
    if j is not None and not children:  # the End Site: where a skipped child would be (a toeless foot's toe)
        skipped = [o for c, p, o in _ACTOR if p == j and c not in sk.present]
        end = skipped[0] if skipped else _END_SITES.get(j, (0.0, 0.05, 0.0))
        e = sk.scale * (sk.u @ (sk.bend[j] @ np.array(end)))
        lines += [f"{pad}\tEnd Site", f"{pad}\t{{", f"{pad}\t\tOFFSET {e[0]:.6f} {e[1]:.6f} {e[2]:.6f}", f"{pad}\t}}"]
    lines.append(f"{pad}}}")


def _frame_values(sk: _FileSkeleton, order: list[str], ch_order: dict[int, list[str]], i: int) -> list[float]:
    """The MOTION values of frame ``i``, joint by joint in hierarchy order."""
    row: list[float] = []
    for k, j in enumerate(order):
        chans = ch_order[k]
        rot_names = [c for c in chans if c.endswith("rotation")]
        seq = "".join(c[0].upper() for c in rot_names)
        if j == "__root__":
            local_g, trans = np.eye(3), np.zeros(3)
        else:
            p = sk.fparent[j]
            local_g = sk.g[j][i] if p is None else sk.g[p][i].T @ sk.g[j][i]
            trans = sk.pos[j][i] if p is None else sk.rpos[j] - sk.rpos[p]
        ang = Rotation.from_matrix(sk.u @ local_g @ sk.u.T).as_euler(seq, degrees=True)
        t_file = sk.scale * (sk.u @ trans)
        vals = dict(zip(rot_names, ang, strict=True))
        for c in chans:
            row.append(t_file["XYZ".index(c[0].upper())] if c.endswith("position") else vals[c])
    return row
