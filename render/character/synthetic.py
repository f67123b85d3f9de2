"""A synthetic skinned humanoid written as glTF 2.0 / GLB / VRM 0.x / VRM 1.0, for tests, docs
and the benchmark: the SMPL-X default rest skeleton (soles on y = 0), capsule limbs and torso,
an ellipsoid head with the 52 ARKit morph targets (plus optional visemes), eyeballs skinned to
eye joints, and a base-colour texture (skin, brows, lips).

Options cover what real exports differ in: joint names (Mixamo with or without ``mixamorig:``,
or anonymous names mapped by the VRM humanoid table), T- or A-pose, arbitrary bone axes (every
joint node's rest frame rotated), an armature scale (FBX's centimetres), VRM 0.x's -z facing.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from b2f.arkit.names import ARKIT_NAMES_52
from b2f.mocap.conventions import NAME_MAPS
from b2f.motion.skeleton import BODY_JOINT_NAMES, default_skeleton
from render.character.gltf_writer import GltfBuilder
from render.character.mapping import VRM_BONES

VISEMES = ("sil", "PP", "FF", "TH", "DD", "kk", "CH", "SS", "nn", "RR", "aa", "E", "I", "O", "U")
#: soles of the default skeleton sit this far below its origin
SOLE_Y = -1.33
#: head ellipsoid centre above the head joint, and radii (metres)
HEAD_CENTRE = np.array([0.0, 0.075, 0.005])
HEAD_RADII = np.array([0.082, 0.112, 0.095])


@dataclass
class HumanoidSpec:
    """What to write (defaults: a Mixamo-named T-pose GLB with the 52 ARKit morphs).

    ``detail`` scales the vertex count (1: about 6k vertices; 2.3: about 15k);
    ``visemes`` adds the 15 Oculus visemes (52 + 15 = 67 morphs); ``vrm`` is ``None``, ``"0"``
    or ``"1"``; ``names`` is ``"mixamo"``, ``"mixamorig"`` or ``"anonymous"``.
    """

    detail: float = 1.0
    visemes: bool = False
    a_pose: bool = False
    bone_axes: bool = False
    armature_scale: float = 1.0
    names: str = "mixamo"
    vrm: str | None = None
    arkit: bool = True
    texture: bool = True
    skin: bool = True
    target_names_short: bool = False  # a damaged file: fewer targetNames than targets
    seed: int = 0


def _joints(spec: HumanoidSpec) -> tuple[list[str], list[int], np.ndarray, list[str]]:
    """Names, parents, world rest positions and the SMPL-X name (or '') of each joint."""
    sk = default_skeleton()
    idx = sk.indices(BODY_JOINT_NAMES)
    smplx = list(BODY_JOINT_NAMES)
    parents = [-1] + [idx.index(int(sk.parents[i])) for i in idx[1:]]
    pos = sk.rest_joints[idx] - [0.0, SOLE_Y, 0.0]
    head = smplx.index("head")
    surface = HEAD_CENTRE + pos[head]
    for side, x in (("left", 0.032), ("right", -0.032)):
        z = HEAD_RADII[2] * np.sqrt(max(0.0, 1 - (x / HEAD_RADII[0]) ** 2 - (0.03 / HEAD_RADII[1]) ** 2)) - 0.006
        smplx.append(f"{side}_eye")
        parents.append(head)
        pos = np.vstack([pos, surface + [x, 0.03, z]])
    if spec.a_pose:
        for side, sign in (("left", 1.0), ("right", -1.0)):
            s = smplx.index(f"{side}_shoulder")
            a = np.radians(-40.0) * sign
            rot = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
            for j in (smplx.index(f"{side}_elbow"), smplx.index(f"{side}_wrist")):
                pos[j] = pos[s] + rot @ (pos[j] - pos[s])
    names = []
    for n in smplx:
        if n.endswith("_eye"):
            mixamo = "LeftEye" if n.startswith("left") else "RightEye"
        else:
            mixamo = NAME_MAPS["mixamo"][n][0]
        names.append({"mixamo": mixamo, "mixamorig": f"mixamorig:{mixamo}"}.get(spec.names, f"bone_{len(names):02d}"))
    return names, parents, pos, smplx


def _cylinder(a: np.ndarray, b: np.ndarray, r0: float, r1: float, around: int, along: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices, triangles and the along-parameter of a closed tapered tube from ``a`` to ``b``."""
    axis = b - a
    length = np.linalg.norm(axis)
    z = axis / length
    helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 0, 1.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    s = np.linspace(-0.08, 1.08, along)
    ang = np.linspace(0, 2 * np.pi, around, endpoint=False)
    cap = np.maximum(np.maximum(-s, s - 1.0), 0.0) / 0.08
    rad = ((r0 + (r1 - r0) * s.clip(0, 1)) * np.sqrt(np.clip(1 - cap**2, 0.5, 1)))[:, None]
    ring = np.cos(ang)[None, :, None] * x + np.sin(ang)[None, :, None] * y
    verts = a + s[:, None, None] * axis + rad[:, :, None] * ring
    r, c = np.meshgrid(np.arange(along - 1), np.arange(around), indexing="ij")
    c1 = (c + 1) % around
    p, q, u, w = r * around + c, r * around + c1, (r + 1) * around + c, (r + 1) * around + c1
    tri = np.concatenate([np.stack([p.ravel(), q.ravel(), u.ravel()], 1), np.stack([q.ravel(), w.ravel(), u.ravel()], 1)])
    return verts.reshape(-1, 3), tri, np.repeat(s, around)


def _ellipsoid(centre: np.ndarray, radii: np.ndarray, n_lat: int, n_lon: int):
    """Vertices, triangles, (theta, phi) and UVs of a UV ellipsoid (front = +z at u = 0.5)."""
    theta = np.linspace(0.02, np.pi - 0.02, n_lat)
    phi = np.linspace(-np.pi, np.pi, n_lon + 1)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    unit = np.stack([np.sin(t) * np.sin(p), np.cos(t), np.sin(t) * np.cos(p)], -1)
    verts = centre + unit * radii
    cols = n_lon + 1
    r, c = np.meshgrid(np.arange(n_lat - 1), np.arange(n_lon), indexing="ij")
    a, b, d, e = r * cols + c, r * cols + c + 1, (r + 1) * cols + c, (r + 1) * cols + c + 1
    tri = np.concatenate([np.stack([a.ravel(), d.ravel(), b.ravel()], 1), np.stack([b.ravel(), d.ravel(), e.ravel()], 1)])
    uv = np.stack([(p + np.pi) / (2 * np.pi), t / np.pi], -1)
    return verts.reshape(-1, 3), tri, np.stack([t, p], -1).reshape(-1, 2), uv.reshape(-1, 2)


#: ARKit name -> (theta / pi, phi (character's left > 0), displacement in the head frame, sigma)
_FACE_RULES: dict[str, tuple[float, float, tuple[float, float, float], float]] = {
    "browInnerUp": (0.33, 0.0, (0, 0.014, 0.002), 0.16),
    "browDownLeft": (0.34, 0.3, (-0.003, -0.012, 0.002), 0.15), "browDownRight": (0.34, -0.3, (0.003, -0.012, 0.002), 0.15),
    "browOuterUpLeft": (0.33, 0.45, (0, 0.014, 0), 0.14), "browOuterUpRight": (0.33, -0.45, (0, 0.014, 0), 0.14),
    "eyeBlinkLeft": (0.40, 0.33, (0, -0.012, 0.004), 0.1), "eyeBlinkRight": (0.40, -0.33, (0, -0.012, 0.004), 0.1),
    "eyeWideLeft": (0.40, 0.33, (0, 0.007, 0), 0.1), "eyeWideRight": (0.40, -0.33, (0, 0.007, 0), 0.1),
    "eyeSquintLeft": (0.50, 0.33, (0, 0.006, 0.002), 0.1), "eyeSquintRight": (0.50, -0.33, (0, 0.006, 0.002), 0.1),
    "cheekPuff": (0.6, 0.0, (0, 0, 0.014), 0.35), "cheekSquintLeft": (0.52, 0.45, (0, 0.008, 0.002), 0.12),
    "cheekSquintRight": (0.52, -0.45, (0, 0.008, 0.002), 0.12),
    "jawOpen": (0.78, 0.0, (0, -0.03, 0.004), 0.22), "jawForward": (0.8, 0.0, (0, 0, 0.012), 0.25),
    "jawLeft": (0.8, 0.0, (0.012, 0, 0), 0.25), "jawRight": (0.8, 0.0, (-0.012, 0, 0), 0.25),
    "mouthSmileLeft": (0.66, 0.28, (0.006, 0.014, 0), 0.09), "mouthSmileRight": (0.66, -0.28, (-0.006, 0.014, 0), 0.09),
    "mouthFrownLeft": (0.68, 0.28, (0, -0.012, 0), 0.09), "mouthFrownRight": (0.68, -0.28, (0, -0.012, 0), 0.09),
    "mouthPucker": (0.66, 0.0, (0, 0, 0.014), 0.12), "mouthFunnel": (0.66, 0.0, (0, 0, 0.012), 0.14),
    "mouthStretchLeft": (0.67, 0.3, (0.01, -0.004, 0), 0.1), "mouthStretchRight": (0.67, -0.3, (-0.01, -0.004, 0), 0.1),
    "noseSneerLeft": (0.5, 0.12, (0, 0.006, 0), 0.07), "noseSneerRight": (0.5, -0.12, (0, 0.006, 0), 0.07),
}  # fmt: skip


def _morphs(names: list[str], tp: np.ndarray, unit_front: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``(M, Vh, 3)`` head morph deltas by name (rules above, others: a small bump)."""
    out = np.zeros((len(names), len(tp), 3), np.float32)
    for k, name in enumerate(names):
        theta0, phi0, d, sigma = _FACE_RULES.get(name, (rng.uniform(0.35, 0.75), rng.uniform(-0.5, 0.5), None, 0.1))
        dist2 = (tp[:, 0] / np.pi - theta0) ** 2 + ((tp[:, 1] - phi0) / np.pi) ** 2
        fall = np.exp(-dist2 / (2 * (sigma / np.pi * 1.2) ** 2)) * (unit_front > 0.1)
        out[k] = fall[:, None] * (np.asarray(d) if d is not None else 0.004 * np.array([0, 0, 1.0]))
    return out


def _texture(size: int = 128) -> np.ndarray:
    """Skin with brows, lips and a hairline in the head's UV layout (u = 0.5 is the front)."""
    img = np.zeros((size, size, 4), np.uint8)
    img[...] = (236, 188, 160, 255)
    v, u = np.mgrid[0:size, 0:size] / size
    phi = (u - 0.5) * 2 * np.pi
    hair = v < 0.22 + 0.1 * (np.abs(phi) > 1.2)
    img[hair] = (70, 45, 30, 255)
    brows = (np.abs(v - 0.33) < 0.015) & (np.abs(np.abs(phi) - 0.3) < 0.17)
    img[brows] = (60, 40, 28, 255)
    lips = (np.abs(v - 0.665) < 0.018) & (np.abs(phi) < 0.3)
    img[lips] = (190, 70, 75, 255)
    return img


def write_humanoid(path: str | Path, spec: HumanoidSpec | None = None) -> Path:
    """Write the synthetic humanoid to ``path`` (``.glb``, ``.gltf`` or ``.vrm``)."""
    spec = spec or HumanoidSpec()
    rng = np.random.default_rng(spec.seed)
    names, parents, pos, smplx = _joints(spec)
    n_j = len(names)
    flip = np.diag([-1.0, 1.0, -1.0]) if spec.vrm == "0" else np.eye(3)  # VRM 0.x faces -z
    # joint rest frames G_j (world): rotated bone axes when asked
    frames = np.tile(np.eye(3), (n_j, 1, 1))
    if spec.bone_axes:
        frames = Rotation.random(n_j, random_state=spec.seed).as_matrix()
    world = np.tile(np.eye(4), (n_j, 1, 1))
    world[:, :3, :3] = flip @ frames
    world[:, :3, 3] = pos @ flip.T
    # --- mesh pieces (world rest, before the flip)
    d = spec.detail
    body = _body_tubes(spec, pos, parents, smplx)
    hv, ht, tp, huv = _ellipsoid(pos[smplx.index("head")] + HEAD_CENTRE, HEAD_RADII, max(12, int(36 * np.sqrt(d))), max(16, int(48 * np.sqrt(d))))
    head_j = smplx.index("head")
    morph_names = (list(ARKIT_NAMES_52) if spec.arkit else []) + ([f"viseme_{v}" for v in VISEMES] if spec.visemes else [])
    unit_front = (hv - (pos[head_j] + HEAD_CENTRE))[:, 2] / HEAD_RADII[2]
    deltas = _morphs(morph_names, tp, unit_front, rng) if morph_names else np.zeros((0, len(hv), 3), np.float32)
    eyes = [_ellipsoid(pos[smplx.index(f"{s}_eye")], np.array([0.012] * 3), 8, 10) for s in ("left", "right")]

    b = GltfBuilder()
    joint_node, armature = _skeleton_nodes(b, spec, names, parents, world)
    tex = b.png_texture(_texture()) if spec.texture else None
    m_skin = b.material(tex)
    m_body = b.material(None, (0.25, 0.42, 0.68, 1.0))
    m_eye = b.material(None, (0.12, 0.10, 0.10, 1.0))
    meshes = _MeshWriter(b, spec, flip, morph_names)
    meshes.add("Body", *body, m_body)
    head_node = meshes.add("Head", hv, ht, np.full((len(hv), 1), head_j), np.ones((len(hv), 1)), m_skin, uv=huv, targets=deltas)
    for k, (ev, et, _, _) in enumerate(eyes):
        meshes.add("EyeLeft" if k == 0 else "EyeRight", ev, et, np.full((len(ev), 1), n_j - 2 + k), np.ones((len(ev), 1)), m_eye)
    b.doc.scenes = [b.g.Scene(nodes=[armature, *meshes.nodes])]
    b.doc.scene = 0
    if spec.vrm:
        _vrm_extension(b, spec.vrm, smplx, joint_node, head_node, morph_names)
    return b.save(path)


def _body_tubes(spec: HumanoidSpec, pos: np.ndarray, parents: list[int], smplx: list[str]
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The body mesh as tubes along the bones: vertices, triangles, joints ``(N, 2)``, weights ``(N, 2)``."""
    d = spec.detail
    around, along = max(8, int(round(16 * np.sqrt(d)))), max(6, int(round(14 * np.sqrt(d))))
    radius = {"pelvis": 0.13, "spine1": 0.13, "spine2": 0.14, "spine3": 0.15, "neck": 0.05, "left_hip": 0.085,
              "left_knee": 0.06, "left_ankle": 0.045, "left_collar": 0.05, "left_shoulder": 0.05,
              "left_elbow": 0.04, "left_wrist": 0.03}
    body_v, body_t, body_j, body_w = [], [], [], []
    offset = 0
    for c in range(1, 22):
        p = parents[c]
        if smplx[c] in ("left_hip", "right_hip", "left_collar", "right_collar") or smplx[p] == "neck":
            continue  # the pelvis and chest tubes cover these short bones; the head is its own mesh
        key = smplx[p].replace("right", "left")
        r0 = radius.get(key, 0.05)
        r1 = radius.get(smplx[c].replace("right", "left"), r0) if smplx[c] not in ("neck",) else r0
        v, t, s = _cylinder(pos[p], pos[c], r0, min(r0, max(r1, 0.7 * r0)), around, along)
        if smplx[c] in ("left_wrist", "right_wrist"):
            v2, t2, s2 = _cylinder(pos[c], pos[c] + (pos[c] - pos[p]) * 0.3, 0.035, 0.03, around, max(4, along // 2))
            body_v += [v, v2]
            body_t += [t + offset, t2 + offset + len(v)]
            body_j += [np.stack([np.full(len(s), p), np.full(len(s), c)], 1), np.stack([np.full(len(s2), c)] * 2, 1)]
            body_w += [_blend(s), np.tile([1.0, 0.0], (len(s2), 1))]
            offset += len(v) + len(v2)
            continue
        body_v.append(v)
        body_t.append(t + offset)
        body_j.append(np.stack([np.full(len(s), p), np.full(len(s), c)], 1))
        body_w.append(_blend(s))
        offset += len(v)
    return np.concatenate(body_v), np.concatenate(body_t), np.concatenate(body_j), np.concatenate(body_w)


def _skeleton_nodes(b: GltfBuilder, spec: HumanoidSpec, names: list[str], parents: list[int], world: np.ndarray
                    ) -> tuple[list[int], int]:
    """The joint nodes under an optional scaled Armature (and the skin): ``(joint nodes, armature)``."""
    n_j = len(names)
    arm = np.diag([spec.armature_scale] * 3 + [1.0])
    joint_node = [b.node(name=n) for n in names]
    inner = world.copy()  # joint frames inside the armature, in its units (FBX: centimetres)
    inner[:, :3, 3] /= spec.armature_scale
    for j in range(n_j):
        local = np.linalg.inv(inner[parents[j]]) @ inner[j] if parents[j] >= 0 else inner[j]
        q = Rotation.from_matrix(local[:3, :3]).as_quat()
        b.doc.nodes[joint_node[j]].translation = local[:3, 3].tolist()
        b.doc.nodes[joint_node[j]].rotation = q.tolist()
        b.doc.nodes[joint_node[j]].children = [joint_node[c] for c in range(n_j) if parents[c] == j]
    armature = b.node(name="Armature", children=[joint_node[0]], scale=[spec.armature_scale] * 3)
    # vertices stored in the armature's units: world = Arm v; IBM_j = (Arm G_j)^-1 Arm
    ibm = np.stack([np.linalg.inv(arm @ inner[j]) @ arm for j in range(n_j)])
    ibm_acc = b.accessor(ibm.transpose(0, 2, 1).reshape(-1, 16).astype(np.float32), "MAT4")
    if spec.skin:
        b.doc.skins.append(b.g.Skin(joints=joint_node, inverseBindMatrices=ibm_acc, skeleton=joint_node[0]))
    return joint_node, armature


class _MeshWriter:
    """Adds skinned meshes (with optional UVs and morph targets) to a :class:`GltfBuilder`."""

    def __init__(self, b: GltfBuilder, spec: HumanoidSpec, flip: np.ndarray, morph_names: list[str]) -> None:
        self.b, self.spec, self.flip, self.morph_names = b, spec, flip, morph_names
        self.nodes: list[int] = []

    def _to_file(self, v: np.ndarray) -> np.ndarray:
        return ((v @ self.flip.T) / self.spec.armature_scale).astype(np.float32)

    def add(self, name, verts, tris, joints, weights, material, uv=None, targets=None) -> int:
        b, spec = self.b, self.spec
        attrs = b.g.Attributes(POSITION=b.accessor(self._to_file(verts), "VEC3", bounds=True))
        if uv is not None:
            attrs.TEXCOORD_0 = b.accessor(uv.astype(np.float32), "VEC2")
        if spec.skin:
            j4 = np.zeros((len(verts), 4), np.uint16)
            w4 = np.zeros((len(verts), 4), np.float32)
            j4[:, : joints.shape[1]], w4[:, : weights.shape[1]] = joints, weights
            attrs.JOINTS_0, attrs.WEIGHTS_0 = b.accessor(j4, "VEC4"), b.accessor(w4, "VEC4")
        prim = b.g.Primitive(attributes=attrs, indices=b.accessor(tris.astype(np.uint32).ravel(), "SCALAR", indices=True), material=material)
        extras = {}
        if targets is not None and len(targets):
            prim.targets = [{"POSITION": b.accessor(self._to_file(t), "VEC3", bounds=True)} for t in targets]
            names_out = [f"morph_{k:02d}" for k in range(len(targets))] if spec.vrm else self.morph_names
            extras = {"targetNames": names_out[:-1] if spec.target_names_short else names_out}
        b.doc.meshes.append(b.g.Mesh(name=name, primitives=[prim], extras=extras))
        node = b.node(name=name, mesh=len(b.doc.meshes) - 1, skin=0 if spec.skin else None)
        self.nodes.append(node)
        return node


def _blend(s: np.ndarray) -> np.ndarray:
    """Weights ``(N, 2)`` to (parent, child) along a tube: rigid, blended over the last quarter."""
    wc = 0.5 * np.clip((s - 0.8) / 0.28, 0.0, 1.0)
    return np.stack([1.0 - wc, wc], 1)


def _vrm_extension(b: GltfBuilder, version: str, smplx: list[str], joint_node: list[int], head_node: int, morph_names: list[str]) -> None:
    bones = {VRM_BONES[n][0]: joint_node[k] for k, n in enumerate(smplx) if n in VRM_BONES}
    bones["leftEye"], bones["rightEye"] = joint_node[smplx.index("left_eye")], joint_node[smplx.index("right_eye")]
    head_mesh = b.doc.nodes[head_node].mesh
    if version == "0":
        groups = [{"name": n[0].upper() + n[1:], "presetName": "unknown", "isBinary": False,
                   "binds": [{"mesh": head_mesh, "index": k, "weight": 100}]} for k, n in enumerate(morph_names)]
        ext = {"exporterVersion": "b2f-test", "specVersion": "0.0",
               "humanoid": {"humanBones": [{"bone": k, "node": v, "useDefaultValues": True} for k, v in bones.items()]},
               "blendShapeMaster": {"blendShapeGroups": groups}}
        b.doc.extensions = {"VRM": ext}
        b.doc.extensionsUsed = ["VRM"]
    else:
        custom = {n: {"morphTargetBinds": [{"node": head_node, "index": k, "weight": 1.0}]} for k, n in enumerate(morph_names)}
        ext = {"specVersion": "1.0", "meta": {"name": "b2f test", "licenseUrl": "https://vrm.dev/licenses/1.0/"},
               "humanoid": {"humanBones": {k: {"node": v} for k, v in bones.items()}},
               "expressions": {"custom": custom}}
        b.doc.extensions = {"VRMC_vrm": ext}
        b.doc.extensionsUsed = ["VRMC_vrm"]
