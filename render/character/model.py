"""A character from a glTF 2.0 / GLB / VRM file, baked into one mesh in world rest space.

Every primitive of every mesh node becomes part of one vertex array: skinned primitives are
put into the world rest pose with their own skin (``sum_k w_k J_k^world IBM_k``, so armature
scales such as FBX's 0.01 disappear), primitives without a skin are bound rigidly to their
nearest ancestor joint. Morph targets are kept by name as world-space deltas of the vertices
they move. Each primitive becomes a material part (:class:`render.parts.MeshPart`: its UVs,
base-colour texture, alpha mode and double-sided flag), which the renderer draws with its
texture; base-colour factors and vertex colours are per-vertex colours (``base_colors``), and
``colors`` also bakes the texture at each vertex (for previews without textures). Untextured
MASK / BLEND faces whose alpha is below the cutoff are dropped (textured ones are cut per pixel
by the renderer). The skeleton is the union of the skins' joints, parents before children.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from contracts.files import sha256_file
from render.character.gltf_io import GltfFile
from render.character.vrm import VrmTables, read_vrm
from render.parts import MeshPart

logger = logging.getLogger(__name__)


@dataclass
class Character:
    """One character, ready to pose.

    Attributes
    ----------
    path, sha256 : the file and its content hash.
    vertices, normals : ``(V, 3)`` float64 world rest pose (metres, y up).
    faces : ``(F, 3)`` int32.
    colors : ``(V, 4)`` float32 albedo (texture baked at the vertices).
    base_colors : ``(V, 4)`` float32 albedo without the texture (the textured parts' vertex colour).
    parts : the material parts (UVs, texture, alpha mode), covering the vertices in order.
    weights : ``(V, J)`` sparse skin weights (rows sum to 1).
    joint_names, joint_parents, joint_rest : the skeleton (``-1`` for roots), rest positions ``(J, 3)``.
    morph_names : ``(M,)`` morph target names (one entry per mesh and target).
    morph_vertices : ``(K,)`` indices of the vertices any morph moves.
    morph_deltas, morph_normal_deltas : ``(M, K, 3)`` float32.
    vrm : the VRM tables (``None`` for plain glTF).
    expressions : VRM expression name -> ``[(morph, weight)]``.
    mesh_ranges : mesh node name -> vertex slice.
    double_sided : any material is double sided.
    """

    path: Path
    sha256: str
    vertices: np.ndarray
    normals: np.ndarray
    faces: np.ndarray
    colors: np.ndarray
    weights: sp.csr_matrix
    joint_names: tuple[str, ...]
    joint_parents: np.ndarray
    joint_rest: np.ndarray
    joint_nodes: tuple[int, ...]
    morph_names: tuple[str, ...]
    morph_vertices: np.ndarray
    morph_deltas: np.ndarray
    morph_normal_deltas: np.ndarray
    vrm: VrmTables | None = None
    expressions: dict[str, list[tuple[int, float]]] = field(default_factory=dict)
    mesh_ranges: dict[str, slice] = field(default_factory=dict)
    double_sided: bool = False
    has_texture: bool = False
    base_colors: np.ndarray | None = None
    parts: list[MeshPart] = field(default_factory=list)

    @property
    def n_vertices(self) -> int:
        return len(self.vertices)

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def n_morphs(self) -> int:
        return len(self.morph_names)

    @property
    def height_m(self) -> float:
        """Rest-pose height: top of the mesh minus its bottom."""
        return float(self.vertices[:, 1].max() - self.vertices[:, 1].min())

    def joint(self, name: str) -> int:
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise ValueError(f"{self.path}: no joint {name!r}") from None


def load_character(path: str | Path) -> Character:
    """Read a ``.glb`` / ``.gltf`` / ``.vrm`` character (see the module docstring).

    Raises ``ValueError`` / ``FileNotFoundError`` with one line naming the file and the problem:
    not glTF, no mesh, no skin, morph-target counts that do not match, compression, KTX2.
    """
    gf = GltfFile(path)
    doc, path = gf.doc, gf.path
    if not doc.meshes:
        raise ValueError(f"{path}: no mesh in the file (a character needs a skinned mesh)")
    if not doc.skins or all(n.skin is None for n in doc.nodes if n.mesh is not None):
        raise ValueError(f"{path}: no skin: the meshes are not bound to a skeleton; export with the armature "
                         "and its skin weights (Blender: select mesh and armature, glTF export with Skinning on)")
    world = gf.node_world()
    node_parents = gf.node_parents()
    joint_nodes = _ordered_joints(doc, node_parents)
    jindex = {n: i for i, n in enumerate(joint_nodes)}
    joint_parents = np.array([_nearest(node_parents[n], node_parents, jindex) for n in joint_nodes], np.int64)
    joint_names = tuple(doc.nodes[n].name or f"joint_{n}" for n in joint_nodes)
    joint_rest = world[list(joint_nodes), :3, 3].copy()

    builder = _MeshBuilder(gf, world, jindex, node_parents)
    for node_index in _scene_nodes(doc, node_parents):
        if doc.nodes[node_index].mesh is not None:
            builder.add_node(node_index)
    if not builder.verts:
        raise ValueError(f"{path}: no triangle mesh in the default scene")
    node_mesh = {i: n.mesh for i, n in enumerate(doc.nodes) if n.mesh is not None}
    vrm = read_vrm(gf.extensions, node_mesh, str(path))
    expressions: dict[str, list[tuple[int, float]]] = {}
    if vrm is not None:
        for name, binds in vrm.expressions.items():
            mapped = [(builder.morph_id[(m, k)], w) for m, k, w in binds if (m, k) in builder.morph_id]
            if mapped:
                expressions[name] = mapped
    ch = builder.finish(path, joint_names, joint_parents, joint_rest, tuple(joint_nodes))
    ch.vrm, ch.expressions = vrm, expressions
    logger.info("%s: %d vertices, %d joints, %d morphs%s", path.name, ch.n_vertices, ch.n_joints,
                ch.n_morphs, f", VRM {vrm.version}" if vrm else "")
    return ch


def _ordered_joints(doc, node_parents: np.ndarray) -> list[int]:
    nodes: list[int] = []
    for skin in doc.skins:
        for j in skin.joints or []:
            if j not in nodes:
                nodes.append(int(j))

    def depth(n: int) -> int:
        d = 0
        while node_parents[n] >= 0:
            n, d = node_parents[n], d + 1
        return d

    return sorted(nodes, key=lambda n: (depth(n), nodes.index(n)))


def _nearest(n: int, node_parents: np.ndarray, jindex: dict[int, int]) -> int:
    while n >= 0 and n not in jindex:
        n = node_parents[n]
    return jindex.get(n, -1)


def _scene_nodes(doc, node_parents: np.ndarray) -> list[int]:
    """Nodes of the default scene (all nodes when the file has no scene)."""
    if not doc.scenes:
        return list(range(len(doc.nodes)))
    scene = doc.scenes[doc.scene or 0]
    out, stack = [], list(reversed(scene.nodes or []))
    while stack:
        n = stack.pop()
        out.append(n)
        stack += list(reversed(doc.nodes[n].children or []))
    return out


class _MeshBuilder:
    """Collects the primitives of mesh nodes into one world rest-pose mesh."""

    def __init__(self, gf: GltfFile, world: np.ndarray, jindex: dict[int, int], node_parents: np.ndarray) -> None:
        self.gf, self.world, self.jindex, self.node_parents = gf, world, jindex, node_parents
        self.verts: list[np.ndarray] = []
        self.normals: list[np.ndarray] = []
        self.colors: list[np.ndarray] = []
        self.base_colors: list[np.ndarray] = []
        self.parts: list[MeshPart] = []
        self.faces: list[np.ndarray] = []
        self.w_rows: list[np.ndarray] = []
        self.w_cols: list[np.ndarray] = []
        self.w_vals: list[np.ndarray] = []
        self.morph_names: list[str] = []
        self.morph_id: dict[tuple[int, int], int] = {}
        self.morph_parts: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []  # (id, vidx, dv, dn)
        self.mesh_ranges: dict[str, slice] = {}
        self.offset = 0
        self.double_sided = False
        self.has_texture = False
        self._images: dict[int, np.ndarray | None] = {}
        self._images_u8: dict[int, np.ndarray | None] = {}

    def add_node(self, node_index: int) -> None:
        doc = self.gf.doc
        node = doc.nodes[node_index]
        mesh = doc.meshes[node.mesh]
        where = f"{self.gf.path}: mesh {mesh.name or node.mesh!r}"
        names = self.gf.json_extras(mesh).get("targetNames")
        counts = {len(p.targets or []) for p in mesh.primitives}
        if len(counts) > 1:
            raise ValueError(f"{where}: its primitives have different morph-target counts {sorted(counts)}")
        n_targets = counts.pop() if counts else 0
        if names is not None and len(names) != n_targets:
            raise ValueError(f"{where}: {n_targets} morph targets but {len(names)} names in extras.targetNames")
        if names is None and n_targets:
            names = self.gf.json_extras(mesh.primitives[0]).get("targetNames") or [f"morph_{k}" for k in range(n_targets)]
        for k in range(n_targets):
            if (node.mesh, k) not in self.morph_id:
                self.morph_id[(node.mesh, k)] = len(self.morph_names)
                self.morph_names.append(str(names[k]))
        start = self.offset
        for p in mesh.primitives:
            self._add_primitive(node_index, node, p, where)
        self.mesh_ranges[node.name or mesh.name or f"mesh_{node.mesh}"] = slice(start, self.offset)

    def _add_primitive(self, node_index: int, node, prim, where: str) -> None:
        gf = self.gf
        if prim.mode not in (None, 4):
            logger.info("%s: primitive mode %s is not triangles, skipped", where, prim.mode)
            return
        a = prim.attributes
        if a.POSITION is None:
            raise ValueError(f"{where}: a primitive has no POSITION")
        pos = gf.accessor(a.POSITION).astype(np.float64)
        n_v = len(pos)
        idx = gf.accessor(prim.indices).reshape(-1).astype(np.int64) if prim.indices is not None else np.arange(n_v)
        if len(idx) % 3 or (len(idx) and idx.max() >= n_v):
            raise ValueError(f"{where}: triangle indices do not fit its {n_v} vertices")
        tri = idx.reshape(-1, 3)
        nrm = gf.accessor(a.NORMAL).astype(np.float64) if a.NORMAL is not None else _face_normals(pos, tri)
        bind, gj, weights = self._binding(node_index, node, a, n_v, where)
        lin = bind[:, :3, :3]
        v0 = np.einsum("vab,vb->va", lin, pos) + bind[:, :3, 3]
        n0 = _unit(np.einsum("vab,vb->va", lin, nrm))
        col, base, uv, image = self._colors(prim, n_v)
        mat = self._material(prim)
        mode = (mat.alphaMode or "OPAQUE") if mat is not None else "OPAQUE"
        cutoff = float(mat.alphaCutoff) if mat is not None and mat.alphaCutoff is not None else 0.5
        keep = self._alpha_keep(prim, col, tri) if image is None else np.ones(len(tri), bool)
        if image is None:  # untextured: alpha already applied by dropping faces
            base[:, 3] = 1.0
        col[:, 3] = 1.0
        self.verts.append(v0)
        self.normals.append(n0)
        self.colors.append(col)
        self.base_colors.append(base)
        self.faces.append(tri[keep] + self.offset)
        normal_image, normal_scale = self._normal_map(mat) if image is not None else (None, 1.0)
        self.parts.append(MeshPart(slice(self.offset, self.offset + n_v), (tri[keep] + self.offset).astype(np.int32),
                                   uv=uv, image=image, alpha_mode=mode if image is not None else "OPAQUE",
                                   alpha_cutoff=cutoff, double_sided=bool(mat is not None and mat.doubleSided),
                                   name=(mat.name or "") if mat is not None else "",
                                   normal_image=normal_image, normal_scale=normal_scale))
        rows = np.repeat(np.arange(n_v) + self.offset, gj.shape[1])
        self.w_rows.append(rows)
        self.w_cols.append(gj.ravel())
        self.w_vals.append(weights.ravel())
        self._add_targets(node, prim, lin, n_v, where)
        self.offset += n_v

    def _binding(self, node_index: int, node, a, n_v: int, where: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Bind matrices per vertex ``(V, 4, 4)``, the joints ``(V, K)`` in the global joint order
        and their weights ``(V, K)``: from the skin, else the node's world matrix and nearest joint."""
        gf = self.gf
        if node.skin is not None and a.JOINTS_0 is not None and a.WEIGHTS_0 is not None:
            skin = gf.doc.skins[node.skin]
            sj = np.array([self.jindex[int(j)] for j in skin.joints], np.int64)
            ibm = (gf.accessor(skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
                   if skin.inverseBindMatrices is not None else np.tile(np.eye(4), (len(sj), 1, 1)))
            jm = self.world[list(skin.joints)] @ ibm  # (Jk, 4, 4)
            joints = gf.accessor(a.JOINTS_0).astype(np.int64)
            weights = gf.accessor(a.WEIGHTS_0).astype(np.float64)
            j1, w1 = getattr(a, "JOINTS_1", None), getattr(a, "WEIGHTS_1", None)
            if j1 is not None and w1 is not None:  # a second set of four influences
                joints = np.concatenate([joints, gf.accessor(j1).astype(np.int64)], 1)
                weights = np.concatenate([weights, gf.accessor(w1).astype(np.float64)], 1)
            if joints.max(initial=0) >= len(sj):
                raise ValueError(f"{where}: JOINTS_0 refers to joint {joints.max()} of a {len(sj)}-joint skin")
            total = weights.sum(1, keepdims=True)
            weights = np.where(total > 1e-8, weights / np.maximum(total, 1e-8), np.eye(weights.shape[1])[0])
            bind = np.einsum("vk,vkab->vab", weights, jm[joints])
            gj = sj[joints]
        else:
            bind = np.broadcast_to(self.world[node_index], (n_v, 4, 4))
            j = _nearest(int(node_index), self.node_parents, self.jindex)
            gj = np.full((n_v, 1), max(j, 0), np.int64)
            weights = np.ones((n_v, 1))
        return bind, gj, weights

    def _add_targets(self, node, prim, lin: np.ndarray, n_v: int, where: str) -> None:
        """The primitive's morph targets, bound like its vertices (only the vertices they move)."""
        gf = self.gf
        for k, target in enumerate(prim.targets or []):
            t = target if isinstance(target, dict) else vars(target)
            dv = gf.accessor(t["POSITION"]).astype(np.float64) if t.get("POSITION") is not None else np.zeros((n_v, 3))
            dn = gf.accessor(t["NORMAL"]).astype(np.float64) if t.get("NORMAL") is not None else np.zeros((n_v, 3))
            if len(dv) != n_v or len(dn) != n_v:
                raise ValueError(f"{where}: morph target {k} has {len(dv)} vertices, the primitive {n_v}")
            moved = np.flatnonzero(np.abs(dv).max(1) > 0)
            if len(moved):
                self.morph_parts.append((self.morph_id[(node.mesh, k)], moved + self.offset,
                                         np.einsum("vab,vb->va", lin[moved], dv[moved]),
                                         np.einsum("vab,vb->va", lin[moved], dn[moved])))

    def _material(self, prim):
        doc = self.gf.doc
        return doc.materials[prim.material] if prim.material is not None and doc.materials else None

    def _colors(self, prim, n_v: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
        """``(baked (V, 4), base (V, 4), uv (V, 2) or None, texture (H, W, 4) uint8 or None)``."""
        col = np.ones((n_v, 4), np.float64)
        uv = image_u8 = texel = None
        mat = self._material(prim)
        if mat is not None:
            pbr = mat.pbrMetallicRoughness
            if pbr is not None:
                if pbr.baseColorFactor is not None:
                    col *= np.asarray(pbr.baseColorFactor, np.float64)
                tex = pbr.baseColorTexture
                if tex is not None and tex.index is not None:
                    uv_acc = getattr(prim.attributes, f"TEXCOORD_{tex.texCoord or 0}", None)
                    image = self._texture(tex.index)
                    if uv_acc is not None and image is not None:
                        uv = self.gf.accessor(uv_acc).astype(np.float64)
                        texel = _sample(image, uv)
                        image_u8 = self._images_u8[self.gf.doc.textures[tex.index].source]
                        self.has_texture = True
            self.double_sided |= bool(mat.doubleSided)
        if prim.attributes.COLOR_0 is not None:
            vc = self.gf.accessor(prim.attributes.COLOR_0).astype(np.float64)
            col[:, : vc.shape[1]] *= vc
        base = col.astype(np.float32)
        baked = (col * texel if texel is not None else col).astype(np.float32)
        return baked, base, None if uv is None else uv.astype(np.float32), image_u8

    def _normal_map(self, mat) -> tuple[np.ndarray | None, float]:
        """The material's tangent-space normal map (uint8, read through the base colour's UVs) and
        its scale; ``(None, 1.0)`` without one, or when it uses other texture coordinates."""
        ref = getattr(mat, "normalTexture", None)
        pbr = mat.pbrMetallicRoughness
        base = pbr.baseColorTexture if pbr is not None else None
        if ref is None or ref.index is None or base is None or (ref.texCoord or 0) != (base.texCoord or 0):
            return None, 1.0
        if self._texture(ref.index) is None:
            return None, 1.0
        scale = 1.0 if getattr(ref, "scale", None) is None else float(ref.scale)
        return self._images_u8[self.gf.doc.textures[ref.index].source], scale

    def _texture(self, index: int) -> np.ndarray | None:
        doc = self.gf.doc
        source = doc.textures[index].source
        ext = doc.textures[index].extensions or {}
        if source is None and ext:
            raise ValueError(f"{self.gf.path}: texture {index} uses {', '.join(ext)} only; re-export with PNG or JPEG textures")
        if source is None:
            return None
        if source not in self._images:
            img = self.gf.image(source)
            # texels as display colours, as the renderer's own colours are (no linearisation)
            self._images_u8[source] = None if img is None else np.asarray(img, np.uint8)
            self._images[source] = None if img is None else self._images_u8[source].astype(np.float32) / 255.0
        return self._images[source]

    def _alpha_keep(self, prim, col: np.ndarray, tri: np.ndarray) -> np.ndarray:
        mat = self._material(prim)
        mode = (mat.alphaMode or "OPAQUE") if mat is not None else "OPAQUE"
        if mode == "OPAQUE" or not len(tri):
            col[:, 3] = 1.0
            return np.ones(len(tri), bool)
        cutoff = float(mat.alphaCutoff) if mode == "MASK" and mat.alphaCutoff is not None else 0.5
        keep = col[tri, 3].mean(1) >= cutoff
        col[:, 3] = 1.0
        return keep

    def finish(self, path: Path, joint_names, joint_parents, joint_rest, joint_nodes) -> Character:
        v = np.concatenate(self.verts)
        n_v = len(v)
        weights = sp.csr_matrix((np.concatenate(self.w_vals), (np.concatenate(self.w_rows), np.concatenate(self.w_cols))),
                                shape=(n_v, len(joint_names)))
        m = len(self.morph_names)
        moved = np.unique(np.concatenate([p[1] for p in self.morph_parts])) if self.morph_parts else np.zeros(0, np.int64)
        where = np.searchsorted(moved, np.arange(n_v)) if len(moved) else None
        dv = np.zeros((m, len(moved), 3), np.float32)
        dn = np.zeros((m, len(moved), 3), np.float32)
        for mid, vidx, d, nd in self.morph_parts:
            cols = where[vidx]
            dv[mid, cols] += d
            dn[mid, cols] += nd
        return Character(
            path=path, sha256=sha256_file(path), vertices=v, normals=np.concatenate(self.normals),
            faces=np.concatenate(self.faces).astype(np.int32), colors=np.concatenate(self.colors),
            weights=weights, joint_names=joint_names, joint_parents=joint_parents, joint_rest=joint_rest,
            joint_nodes=joint_nodes, morph_names=tuple(self.morph_names), morph_vertices=moved,
            morph_deltas=dv, morph_normal_deltas=dn, mesh_ranges=self.mesh_ranges,
            double_sided=self.double_sided, has_texture=self.has_texture,
            base_colors=np.concatenate(self.base_colors), parts=self.parts,
        )  # fmt: skip


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > 1e-12, v / np.maximum(n, 1e-12), np.array([0.0, 0.0, 1.0]))


def _face_normals(pos: np.ndarray, tri: np.ndarray) -> np.ndarray:
    fn = np.cross(pos[tri[:, 1]] - pos[tri[:, 0]], pos[tri[:, 2]] - pos[tri[:, 0]])
    out = np.zeros_like(pos)
    for k in range(3):
        np.add.at(out, tri[:, k], fn)
    return _unit(out)


def _sample(image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Nearest texel ``(V, 4)`` of ``image (H, W, 4)`` at glTF UVs (origin top-left, repeat)."""
    h, w = image.shape[:2]
    x = np.floor((uv[:, 0] % 1.0) * w).astype(np.int64).clip(0, w - 1)
    y = np.floor((uv[:, 1] % 1.0) * h).astype(np.int64).clip(0, h - 1)
    return image[y, x].astype(np.float64)
