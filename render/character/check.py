"""What the toolkit makes of a character file (``b2f character check``: :mod:`render.character.cli`).

Prints (and writes as JSON) the SMPL-X joints mapped (SMPL-X name -> character joint), the ARKit
names found and missing, the height, vertex / triangle / joint / morph counts. The preview
sheet shows the bind pose, a walk frame and six expressions in the face close-up. The JSON keys
``arkit_found``, ``arkit_missing``, ``joints_mapped`` and ``height_m`` are pinned.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from b2f.motion.skeleton import BODY_JOINT_NAMES, SMPLX_JOINT_NAMES
from contracts.arkit import ARKIT_DIM
from render.avatar.expressions import expression_weights
from render.character.rig import CharacterRig
from render.compose import Stage, main_camera_pose
from render.config import RenderConfig
from render.motion import BodyMotion, SideSpec
from render.stimulus import PairRenderer, _Cache, _relaxed_arms, gl_context
from render.video import write_png

#: the expressions of the preview sheet (render.avatar.expressions)
PREVIEW_EXPRESSIONS = ("neutral", "happy", "sad", "angry", "surprised", "strained")


def report(rig: CharacterRig) -> dict[str, Any]:
    """The check's facts as a JSON-ready dict (pinned keys: see the module docstring)."""
    c = rig.character
    fmt = "gltf" if c.path.suffix.lower() == ".gltf" else "glb"
    if c.vrm is not None:
        fmt = f"vrm {c.vrm.version}"
    eyes = {s: c.joint_names[j] for s, j in zip(("left", "right"), rig.skeleton.eyes, strict=True) if j >= 0}
    return {
        "file": str(c.path), "sha256": c.sha256, "format": fmt,
        "skeleton_convention": rig.skeleton.convention,
        "joints_mapped": rig.skeleton.named(c),
        "eyes": eyes,
        "arkit_found": list(rig.face.found),
        "arkit_missing": list(rig.face.missing),
        "arkit_sources": dict(rig.face.sources),
        "height_m": round(c.height_m, 4),
        "vertices": c.n_vertices, "triangles": int(len(c.faces)), "joints": c.n_joints, "morphs": c.n_morphs,
        "textured": c.has_texture,
        "mapping_file": None if rig.mapping is None else str(rig.mapping.path),
    }  # fmt: skip


def walk_body(n_frames: int = 30, fps: int = 30):
    """A procedural walk (legs and arms swinging, 1.1 m/s forward) for previews."""
    t = np.arange(n_frames) / fps
    j = {name: SMPLX_JOINT_NAMES.index(name) - 1 for name in SMPLX_JOINT_NAMES[1:22]}
    ph = 2 * np.pi * 0.9 * t
    pose = np.zeros((n_frames, 21, 3), np.float32)
    for side, sign in (("left", 1.0), ("right", -1.0)):
        pose[:, j[f"{side}_hip"], 0] = -0.45 * sign * np.sin(ph)
        pose[:, j[f"{side}_knee"], 0] = 0.6 * np.maximum(0, sign * np.sin(ph + 0.9)) + 0.05
        pose[:, j[f"{side}_shoulder"], 2] = -1.25 * sign
        pose[:, j[f"{side}_shoulder"], 1] = 0.35 * sign * np.sin(ph) * sign
        pose[:, j[f"{side}_elbow"], 1] = -0.25 * sign
    trans = np.zeros((n_frames, 3), np.float32)
    trans[:, 1] = 0.93 + 0.015 * np.cos(2 * ph)
    trans[:, 2] = 1.1 * t
    return BodyMotion(np.zeros((n_frames, 3)), pose, trans)


def preview_sheet(rig: CharacterRig, out_png: str | Path, config: RenderConfig | None = None, tile: int = 256) -> Path:
    """Bind pose, a walk frame and six expressions in close-up, labelled, as one PNG."""
    # pyrender: only after the entry point's render.gl.configure()
    from render.scene import StageScene

    config = config or RenderConfig()
    cfg = RenderConfig.for_size(tile, tile, character=rig.character.path,
                                character_mapping=None if rig.mapping is None else rig.mapping.path)
    cache = _Cache()
    cache.characters[(str(cfg.character), str(cfg.character_mapping), rig.key)] = rig
    walk = walk_body(30)
    n_e = len(PREVIEW_EXPRESSIONS)
    faces = np.stack([expression_weights(e) for e in PREVIEW_EXPRESSIONS]).astype(np.float32)

    still = BodyMotion(np.zeros((n_e, 3)), _relaxed_arms(n_e), np.tile([0.0, 0.93, 0.0], (n_e, 1)))
    walk_pair = PairRenderer(SideSpec(walk, np.zeros((30, ARKIT_DIM), np.float32)), SideSpec(walk, np.zeros((30, ARKIT_DIM), np.float32)), cfg, cache)
    face_pair = PairRenderer(SideSpec(still, faces), SideSpec(still, faces), cfg, cache)
    c = rig.character
    tiles, labels = [], []
    with gl_context(cfg) as gl:
        # bind pose: the rest mesh as stored, seen from its own front
        scene = StageScene(cfg)
        scene.add_side(c.faces, c.base_colors if c.parts else c.colors, c.vertices.astype(np.float32),
                       c.normals.astype(np.float32), c.double_sided, parts=c.parts or None)
        heading = _rest_heading(rig)
        stage = Stage(heading=heading, floor_y=float(c.vertices[:, 1].min()))
        scene.set_stage(stage.heading, stage.floor_y)
        root = c.joint_rest[rig.skeleton.joints[0]]
        pose = _centred(main_camera_pose(stage, root, cfg), stage, root, cfg)
        bg = scene.background(gl, pose, root[[0, 2]])
        scene.set_frame(gl, 0, c.vertices.astype(np.float32), c.normals.astype(np.float32), pose, pose)
        tiles.append(scene.render_main(gl, 0, bg)[..., :3].copy())
        labels.append("bind pose")
        # a walk frame
        m = walk_pair.motions[0]
        i = 12
        scene = StageScene(cfg)
        v, n = m.frame(i)
        scene.add_side(m.faces, m.colors, v, n, m.double_sided, parts=m.parts)
        scene.set_stage(walk_pair.stage.heading, walk_pair.stage.floor_y)
        pose = _centred(main_camera_pose(walk_pair.stage, m.positions[i, 0], cfg), walk_pair.stage, m.positions[i, 0], cfg)
        bg = scene.background(gl, pose, m.positions[i, 0, [0, 2]])
        scene.set_frame(gl, 0, v, n, pose, walk_pair.inset_poses(0)[i])
        tiles.append(scene.render_main(gl, 0, bg)[..., :3].copy())
        labels.append("walk")
        # six expressions in the close-up
        m = face_pair.motions[0]
        insets = face_pair.inset_poses(0)
        scene = StageScene(cfg)
        v, n = m.frame(0)
        scene.add_side(m.faces, m.colors, v, n, m.double_sided, parts=m.parts, head_mask=m.head_mask)
        scene.set_stage(face_pair.stage.heading, face_pair.stage.floor_y)
        for k, name in enumerate(PREVIEW_EXPRESSIONS):
            v, n = m.frame(k)
            scene.set_frame(gl, 0, v, n, face_pair.main_pose(0, k), insets[k])
            tiles.append(scene.render_inset(gl, 0, tile)[..., :3].copy())
            labels.append(name)
    return write_png(_sheet(rig, tiles, labels, tile), out_png)


def _sheet(rig: CharacterRig, tiles: list[np.ndarray], labels: list[str], tile: int) -> np.ndarray:
    """The tiles, four per row, labelled, under a title line with the character's counts."""
    c = rig.character
    label_h = 22
    cols = 4
    rows = -(-len(tiles) // cols)
    sheet = Image.new("RGB", (cols * tile, rows * (tile + label_h) + 28), (250, 250, 250))
    draw = ImageDraw.Draw(sheet)
    font = ImageFont.load_default(size=14)
    missing = len(rig.face.missing)
    title = (f"{c.path.name}: {c.n_vertices} vertices, {c.n_morphs} morphs, {len(rig.skeleton.named(c))}/22 joints mapped, "
             f"ARKit {len(rig.face.found)} found / {missing} missing, height {c.height_m:.2f} m")
    draw.text((6, 6), title, fill=(20, 20, 20), font=font)
    for k, (img, label) in enumerate(zip(tiles, labels, strict=True)):
        x, y = (k % cols) * tile, 28 + (k // cols) * (tile + label_h)
        sheet.paste(Image.fromarray(img), (x, y))
        draw.text((x + tile / 2, y + tile + label_h / 2), label, fill=(20, 20, 20), font=font, anchor="mm")
    return np.asarray(sheet)


def _rest_heading(rig: CharacterRig) -> np.ndarray:
    """Unit xz facing of the character's rest pose (from its hips: left minus right, times up)."""
    j = rig.skeleton.joints
    left = rig.character.joint_rest[j[BODY_JOINT_NAMES.index("left_hip")]]
    right = rig.character.joint_rest[j[BODY_JOINT_NAMES.index("right_hip")]]
    f = np.cross(left - right, [0.0, 1.0, 0.0])
    f = np.array([f[0], f[2]])
    return f / max(np.linalg.norm(f), 1e-9)


def _centred(pose: np.ndarray, stage, root: np.ndarray, cfg: RenderConfig) -> np.ndarray:
    """The full-body camera moved sideways so the body is centred (the study keeps it left of
    centre, clear of the inset)."""
    side = np.cross([0.0, 1.0, 0.0], [stage.heading[0], 0.0, stage.heading[1]])
    out = pose.copy()
    out[:3, 3] -= cfg.camera_lateral * side
    return out
