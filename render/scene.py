"""The pyrender scene built once per pair (:class:`StageScene`), and where its parts come from.

Per side: the avatar mesh (one primitive per material part), a head-only copy of it for the face
close-up, a main and an inset camera, three soft contact-shadow blobs; shared: the floor. Per
frame only the vertex buffers (uploaded in place with ``glBufferSubData``) and node poses change.

Image pipeline (:class:`OffscreenContext`, ``render/offscreen.py``): every view renders into our
own sRGB framebuffer, so blending and the multisample resolve average linear light.
Anti-aliasing is multisampling (``samples`` per pixel, resolved by a blit) or supersampling
(:func:`supersample`, ``render/antialias.py``: rendered ``k`` times larger, area-filtered in
linear light). The names the callers import from here (the context, textures, meshes, cameras,
lighting and floor) live in their own modules and are re-exported.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyrender

from render.antialias import downsample, ssaa_factor, supersample
from render.cameras import SubwindowCamera, look_at
from render.config import RenderConfig
from render.dynamic_mesh import DynamicMesh
from render.floor import Floor, ShadowTexture
from render.lighting import Lighting
from render.offscreen import OffscreenContext
from render.parts import MeshPart, single_part, subset_parts
from render.srgb import linear_to_srgb, srgb_to_linear
from render.textures import SrgbTexture, TextureCache, texture

__all__ = ["DynamicMesh", "Floor", "Lighting", "OffscreenContext", "ShadowTexture", "SrgbTexture", "StageScene",
           "SubwindowCamera", "TextureCache", "downsample", "linear_to_srgb", "look_at", "srgb_to_linear",
           "ssaa_factor", "supersample", "texture"]


def _same_points(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    """Whether two optional point arrays are both absent or equal."""
    return (a is None and b is None) or (a is not None and b is not None and np.array_equal(a, b))


@dataclass
class _Side:
    """One side's meshes, cameras and the frame set last."""

    body: DynamicMesh
    body_node: pyrender.Node
    head: DynamicMesh | None
    head_node: pyrender.Node | None
    head_vertices: np.ndarray | None
    main_camera: pyrender.Node
    inset_camera: pyrender.Node
    shadow_points: np.ndarray | None = None  # (3, 3) pelvis, left foot, right foot (world)
    vertices: np.ndarray | None = None  # (V, 3) world, the frame set last
    normals: np.ndarray | None = None
    tangents: np.ndarray | None = None  # (V, 4) of its normal-mapped vertices (render.tangents)
    uploaded: bool = False  # the frame set last is lit and in the vertex buffers
    reduced: bool = False  # the body mesh has fewer triangles than the head copy (render.lod)
    body_faces: np.ndarray | None = None  # (F, 3) the whole mesh's triangles
    head_faces: np.ndarray | None = None  # (F', 3) the head copy's triangles (its own vertex indices)


class StageScene:
    """One pyrender scene for all sides of a pair (pyrender re-uploads every mesh when one
    renderer alternates between scenes): per side an avatar mesh, its head-only copy and two
    cameras; a shared floor (:class:`Floor`) re-shaded per view with that side's contact shadow.
    Only the rendered side's meshes are visible in a render; the close-up sees the head-only copy
    alone.
    """

    def __init__(self, config: RenderConfig, textures: TextureCache | None = None) -> None:
        self.config = c = config
        self.textures = textures if textures is not None else TextureCache()
        self.scene = pyrender.Scene(bg_color=(*c.background, 1.0), ambient_light=(c.ambient,) * 3)
        self.floor = Floor(c.floor, c.contact_shadow)
        self.floor_node = self.scene.add(self.floor.mesh)
        self.lighting = Lighting(c, np.array([0.0, 1.0]))
        self._uniforms = self.lighting.uniforms()
        self.sides: list[_Side] = []
        self._floor_y = 0.0
        self._floor_xz = np.zeros(2)
        self._backdrops: dict[bytes, np.ndarray] = {}
        self._same: dict[tuple[int, int], bool] = {}

    # backwards-compatible views of the sides
    @property
    def avatars(self) -> list[DynamicMesh]:
        return [s.body for s in self.sides]

    @property
    def main_cameras(self) -> list[pyrender.Node]:
        return [s.main_camera for s in self.sides]

    @property
    def inset_cameras(self) -> list[pyrender.Node]:
        return [s.inset_camera for s in self.sides]

    def add_side(self, faces: np.ndarray, colors: np.ndarray, vertices: np.ndarray, normals: np.ndarray,
                 double_sided: bool = False, parts: list[MeshPart] | None = None,
                 head_mask: np.ndarray | None = None, body_parts: list[MeshPart] | None = None) -> int:
        """Add one side's avatar mesh and cameras; returns the side index.

        ``colors`` are display (sRGB) albedo; ``parts`` the materials (default: one opaque part,
        ``double_sided``: no back-face culling); ``head_mask (V,)`` bool marks the head's vertices,
        which the close-up camera sees alone (``None``: it sees the whole mesh). ``body_parts``:
        the same parts with fewer triangles (``render.lod``) for the full-body view, used when
        the close-up has its head copy of ``parts`` (so it keeps every triangle).
        """
        c = self.config
        albedo = np.asarray(colors, np.float32).copy()
        albedo[:, :3] = srgb_to_linear(albedo[:, :3])
        parts = parts if parts is not None else single_part(len(vertices), faces, double_sided)
        lights = self.light_uniforms if c.normal_maps else None
        head = head_node = head_index = None
        if head_mask is not None and c.inset_head_only:
            hparts, head_index = subset_parts(parts, np.asarray(head_mask, bool))
            if hparts:
                head = DynamicMesh(faces, albedo[head_index], vertices[head_index], normals[head_index], parts=hparts,
                                   textures=self.textures, lights=lights)
            else:
                head_index = None
        reduced = head is not None and body_parts is not None and body_parts is not parts
        if reduced:
            parts = body_parts
        body = DynamicMesh(faces, albedo, vertices, normals, parts=parts, textures=self.textures, lights=lights)
        body_node = self.scene.add(body.mesh)
        if head is not None:
            head_node = self.scene.add(head.mesh)
        main = self.scene.add(SubwindowCamera(
            yfov=np.radians(c.camera_yfov_deg), aspectRatio=c.width / c.height, znear=0.3, zfar=40.0))
        inset = self.scene.add(SubwindowCamera(
            yfov=np.radians(c.inset_yfov_deg), aspectRatio=1.0, znear=0.05, zfar=10.0))
        self.sides.append(_Side(body, body_node, head, head_node, head_index, main, inset, reduced=reduced,
                                body_faces=np.concatenate([p.faces for p in parts]),
                                head_faces=None if head is None else np.concatenate([p.faces for p in head.parts])))
        return len(self.sides) - 1

    def set_stage(self, heading: np.ndarray, floor_y: float) -> None:
        """Orient the lights for a camera looking along ``-heading`` (unit xz vector)."""
        self.lighting = Lighting(self.config, heading)
        self._uniforms = self.lighting.uniforms()
        self._floor_y = floor_y

    def light_uniforms(self) -> dict:
        """The current light rig as the shader's uniforms (normal-mapped parts, lit per pixel)."""
        return self._uniforms

    def set_frame(self, gl: OffscreenContext, side: int, vertices: np.ndarray, normals: np.ndarray,
                  main_pose: np.ndarray, inset_pose: np.ndarray, shadow_points: np.ndarray | None = None) -> None:
        """Set one frame of ``side``'s avatar and place its cameras.

        ``shadow_points``: ``(3, 3)`` world pelvis, left and right foot, where the contact shadow
        blobs go (``None``: no contact shadow). The mesh is lit on the CPU and uploaded when the
        side is first drawn in this frame (:meth:`_upload`): side B of a one-body pair whose face
        equals side A's is never drawn, so it costs no lighting, tangents or upload."""
        s = self.sides[side]
        s.vertices, s.normals = np.array(vertices), np.array(normals)  # copies: a source may reuse its buffers
        s.tangents, s.uploaded = None, False
        self.scene.set_pose(s.main_camera, main_pose)
        self.scene.set_pose(s.inset_camera, inset_pose)
        s.shadow_points = shadow_points

    def _upload(self, gl: OffscreenContext, side: int) -> None:
        """Light ``side``'s frame on the CPU and upload it (body and head copy), once per frame."""
        s = self.sides[side]
        if s.uploaded or s.vertices is None:
            return
        vertices, normals = s.vertices, s.normals
        lit = self.lighting.shade(s.body.albedo, normals)
        tangents = self._tangents(side, vertices, normals)
        s.body.update(gl, vertices, normals, lit, tangents)
        s.tangents = tangents
        if s.head is not None:
            h = s.head_vertices
            # the head copy's own tangents when the body's come from fewer triangles
            shared = None if tangents is None or s.reduced else tangents[h]
            s.head.update(gl, vertices[h], normals[h], lit[h], shared)
        s.uploaded = True

    def _tangents(self, side: int, vertices: np.ndarray, normals: np.ndarray) -> np.ndarray | None:
        """The normal-mapped vertices' tangents of ``side``'s frame: another side's, computed this
        frame, when its normal-mapped vertices and normals are the same (one body, two faces)."""
        s = self.sides[side]
        mapped = s.body.per_pixel
        if not mapped.any():
            return None
        for k, other in enumerate(self.sides):
            if (k != side and other.uploaded and other.tangents is not None
                    and other.body.per_pixel.shape == mapped.shape
                    and np.array_equal(other.vertices[mapped], vertices[mapped])
                    and np.array_equal(other.normals[mapped], normals[mapped])):
                return other.tangents
        return s.body.tangents(vertices, normals)

    def _show(self, side: int | None, view: str) -> None:
        for k, s in enumerate(self.sides):
            mine = k == side
            head_only = view == "inset" and s.head is not None
            s.body.mesh.is_visible = mine and not head_only
            if s.head is not None:
                s.head.mesh.is_visible = mine and head_only
        self.floor_node.mesh.is_visible = view == "main"

    def background(self, gl: OffscreenContext, main_pose: np.ndarray, root_xz: np.ndarray) -> np.ndarray:
        """``(height, width, 4)`` the main view without avatars (sky and floor under ``main_pose``);
        the floor stays where this puts it (centred under ``root_xz``) until :meth:`set_floor`."""
        self.set_floor(root_xz)
        self._shade_floor(gl, None)
        self._show(None, "main")
        self.scene.main_camera_node = self.sides[0].main_camera if self.sides else self.scene.add(
            pyrender.PerspectiveCamera(yfov=np.radians(self.config.camera_yfov_deg)))
        self.scene.set_pose(self.scene.main_camera_node, main_pose)
        self.scene.bg_color = np.array((*self.config.background, 1.0))
        return self._render(gl, (self.config.width, self.config.height)).copy()

    def set_floor(self, root_xz: np.ndarray) -> None:
        """Centre the floor (with its radial fall-off) under ``root_xz``: with a camera that
        follows the root, the floor looks the same in every frame but for the contact shadow."""
        self._floor_xz = np.asarray(root_xz, np.float64)
        floor = np.eye(4)
        floor[:3, 3] = (root_xz[0], self._floor_y, root_xz[1])
        self.scene.set_pose(self.floor_node, floor)

    def _shade_floor(self, gl: OffscreenContext, side: int | None) -> None:
        points = None if side is None else self.sides[side].shadow_points
        self.floor.shade(gl, self._floor_xz, self._floor_y, points)

    def _render(self, gl: OffscreenContext, size: tuple[int, int]) -> np.ndarray:
        c = self.config
        if c.antialias == "ssaa":
            return supersample(gl, self.scene, *size, ssaa_factor(c.aa_samples))
        return gl.render(self.scene, *size, samples=c.aa_samples if c.antialias == "msaa" else 1)

    def render_main(self, gl: OffscreenContext, side: int, backdrop: np.ndarray | None = None,
                    root_xz: np.ndarray | None = None) -> np.ndarray:
        """``(height, width, 4)`` RGBA full-body view of ``side``: floor, contact shadow, avatar
        (``backdrop`` is accepted for older callers and not used; ``root_xz`` moves the floor).

        Only the window around the avatar and its shadow is rendered (:class:`SubwindowCamera`),
        over the empty stage seen from the same place relative to the floor (rendered once and
        kept: the floor moves with the followed root), so the rest of the side costs nothing."""
        c = self.config
        if root_xz is not None:
            self.set_floor(root_xz)
        s = self.sides[side]
        camera = s.main_camera
        pose = self.scene.get_pose(camera)
        full = self._backdrop(gl, camera, pose)
        self._shade_floor(gl, side)
        self._show(side, "main")
        self.scene.main_camera_node = camera
        self.scene.bg_color = np.array((*c.background, 1.0))
        box = self._changed_box(side, pose)
        if box is None:
            return full
        self._upload(gl, side)
        return self._render_window(gl, camera, box, (c.width, c.height), full)

    def render_main_like(self, gl: OffscreenContext, side: int, like: int, like_image: np.ndarray,
                         root_xz: np.ndarray | None = None) -> np.ndarray:
        """:meth:`render_main` of ``side`` given side ``like``'s main view ``like_image``: when
        both show the same body from the same camera (same mesh, camera pose, floor and shadow;
        a static or misaligned face beside the aligned one), only the window around the vertices
        that differ (the face) is rendered over a copy of ``like_image``; else a full render."""
        c = self.config
        if root_xz is not None:
            self.set_floor(root_xz)
        s, o = self.sides[side], self.sides[like]
        same = (s.vertices is not None and o.vertices is not None and s.vertices.shape == o.vertices.shape
                and np.array_equal(self.scene.get_pose(s.main_camera), self.scene.get_pose(o.main_camera))
                and _same_points(s.shadow_points, o.shadow_points) and self._same_albedo(side, like))
        if not same:
            return self.render_main(gl, side)
        moved = np.any(s.vertices != o.vertices, axis=1) | np.any(s.normals != o.normals, axis=1)
        full = like_image.copy()
        if not moved.any():
            return full
        faces = s.body_faces
        touched = faces[np.any(moved[faces], axis=1)].ravel()  # every vertex of a changed triangle
        camera = s.main_camera
        # where either side's changed triangles lie (side A's drawn pixels there are replaced)
        box = self._pixel_box(np.concatenate([s.vertices[touched], o.vertices[touched]]), self.scene.get_pose(camera))
        if box is None:
            return full
        self._upload(gl, side)
        self._shade_floor(gl, side)
        self._show(side, "main")
        self.scene.main_camera_node = camera
        self.scene.bg_color = np.array((*c.background, 1.0))
        return self._render_window(gl, camera, box, (c.width, c.height), full)

    def _render_window(self, gl: OffscreenContext, camera, box: tuple[int, int, int, int],
                       view: tuple[int, int], full: np.ndarray) -> np.ndarray:
        """Render only ``box`` ``(x0, y0, x1, y1)`` of ``camera``'s ``view`` ``(width, height)``
        into ``full`` (the scene already shows the side and has ``camera`` as its main camera)."""
        x0, y0, x1, y1 = box
        camera.camera.window = (x0, y0, x1, y1, *view)
        try:
            full[y0:y1, x0:x1] = self._render(gl, (x1 - x0, y1 - y0))
        finally:
            camera.camera.window = None
        return full

    def _same_albedo(self, a: int, b: int) -> bool:
        key = (a, b)
        if key not in self._same:
            x, y = self.sides[a].body, self.sides[b].body
            self._same[key] = x.albedo.shape == y.albedo.shape and bool(np.array_equal(x.albedo, y.albedo)) and all(
                p.vertices == q.vertices and np.array_equal(p.faces, q.faces) and p.image is q.image
                for p, q in zip(x.parts, y.parts, strict=False)) and len(x.parts) == len(y.parts)
        return self._same[key]

    def _backdrop(self, gl: OffscreenContext, camera: pyrender.Node, pose: np.ndarray) -> np.ndarray:
        """A copy of the empty stage (sky, unshadowed floor) from ``pose``, rendered once per
        pose relative to the floor's centre."""
        rel = pose.copy()
        rel[:3, 3] -= (self._floor_xz[0], self._floor_y, self._floor_xz[1])
        key = np.round(rel, 6).tobytes()
        if key not in self._backdrops:
            self._shade_floor(gl, None)
            self._show(None, "main")
            self.scene.main_camera_node = camera
            self.scene.bg_color = np.array((*self.config.background, 1.0))
            self._backdrops[key] = self._render(gl, (self.config.width, self.config.height)).copy()
        return self._backdrops[key].copy()

    #: pixels around the avatar's and the shadow's projected extent that are rendered too
    WINDOW_PAD = 3

    def _changed_box(self, side: int, pose: np.ndarray) -> tuple[int, int, int, int] | None:
        """``(x0, y0, x1, y1)`` of the main view that differs from the empty stage: the side's
        avatar vertices and its contact-shadow blobs (squares on the floor, one texel wider)."""
        s = self.sides[side]
        points = [] if s.vertices is None else [np.asarray(s.vertices, np.float64)]
        grow = 2 * self.floor.EXTENT / self.floor.TEXELS
        for xz, radius, _ in self.floor.blobs(self._floor_y, s.shadow_points):
            r = radius + 2 * grow
            points.append(np.array([[xz[0] + dx, self._floor_y, xz[1] + dz] for dx in (-r, r) for dz in (-r, r)]))
        if not points:
            return None
        return self._pixel_box(np.concatenate(points), pose)

    def _pixel_box(self, pts: np.ndarray, pose: np.ndarray, view: tuple[float, int, int, float] | None = None
                   ) -> tuple[int, int, int, int] | None:
        """``(x0, y0, x1, y1)`` pixels of a view (``pose``; ``view = (yfov_deg, width, height,
        znear)``, default the main view) around world ``pts (N, 3)``, ``WINDOW_PAD`` wider,
        clipped to the view; ``None`` when nothing is in view."""
        c = self.config
        yfov, width, height, near = view or (c.camera_yfov_deg, c.width, c.height, 0.3)
        cam = np.linalg.inv(pose)
        q = pts @ cam[:3, :3].T + cam[:3, 3]
        q = q[q[:, 2] < -near]  # in front of the near plane
        if not len(q):
            return None
        f = 0.5 * height / np.tan(np.radians(yfov) / 2)
        x = width / 2 + f * q[:, 0] / -q[:, 2]
        y = height / 2 - f * q[:, 1] / -q[:, 2]
        pad = self.WINDOW_PAD
        x0, y0 = max(0, int(np.floor(x.min())) - pad), max(0, int(np.floor(y.min())) - pad)
        x1, y1 = min(width, int(np.ceil(x.max())) + pad), min(height, int(np.ceil(y.max())) + pad)
        if x1 <= x0 or y1 <= y0:
            return None
        return x0, y0, x1, y1

    def render_inset_like(self, gl: OffscreenContext, side: int, like: int, like_image: np.ndarray,
                          size: int) -> np.ndarray:
        """:meth:`render_inset` of ``side`` given side ``like``'s close-up ``like_image``: when
        both close-up cameras and meshes agree (one body), only the window around the head's
        vertices that differ (the face's moving parts) is rendered over a copy; else a full render."""
        s, o = self.sides[side], self.sides[like]
        camera = s.inset_camera
        pose = self.scene.get_pose(camera)
        same = (s.vertices is not None and o.vertices is not None and s.vertices.shape == o.vertices.shape
                and like_image.shape[:2] == (size, size)
                and np.array_equal(pose, self.scene.get_pose(o.inset_camera)) and self._same_albedo(side, like))
        if not same:
            return self.render_inset(gl, side, size)
        idx = s.head_vertices if s.head is not None else slice(None)
        faces = s.head_faces if s.head is not None else s.body_faces
        v = s.vertices[idx]
        moved = np.any(v != o.vertices[idx], axis=1) | np.any(s.normals[idx] != o.normals[idx], axis=1)
        full = like_image.copy()
        if not moved.any():
            return full
        touched = faces[np.any(moved[faces], axis=1)].ravel()
        box = self._pixel_box(np.concatenate([v[touched], o.vertices[idx][touched]]), pose,
                              (self.config.inset_yfov_deg, size, size, 0.05))
        if box is None:
            return full
        self._upload(gl, side)
        self._show(side, "inset")
        self.scene.main_camera_node = camera
        self.scene.bg_color = np.array((*self.config.inset_background, 1.0))
        return self._render_window(gl, camera, box, (size, size), full)

    def render_inset(self, gl: OffscreenContext, side: int, size: int) -> np.ndarray:
        """``(size, size, 4)`` RGBA face close-up of ``side`` (the head alone) on the inset
        background colour, rendered at its own pixel size."""
        self._upload(gl, side)
        self._show(side, "inset")
        self.scene.main_camera_node = self.sides[side].inset_camera
        self.scene.bg_color = np.array((*self.config.inset_background, 1.0))
        return self._render(gl, (size, size))
