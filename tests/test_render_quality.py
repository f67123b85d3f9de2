"""Image quality through real OSMesa: anti-aliasing against a supersampled reference, textures,
the head-only close-up, the fitted body camera, and one inset-size rule for render and study build."""

from __future__ import annotations

import numpy as np
import pytest

from render.config import RenderConfig

pyrender = pytest.importorskip("pyrender")

W, H = 64, 48


@pytest.fixture(scope="module")
def gl(gl_ok):
    from render.scene import OffscreenContext

    with OffscreenContext(4 * W, 4 * H, samples=4) as ctx:
        yield ctx


def _tilted_square_scene():
    """A white square rotated 20 degrees on black: straight edges at every sub-pixel phase."""
    from render.scene import DynamicMesh, look_at

    a = np.radians(20)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    xy = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float) @ rot.T * 0.45
    v = np.column_stack([xy, np.zeros(4)]).astype(np.float32)
    n = np.tile([0, 0, 1.0], (4, 1)).astype(np.float32)
    mesh = DynamicMesh(np.array([[0, 1, 2], [0, 2, 3]], np.int32), np.ones((4, 4), np.float32), v, n)
    scene = pyrender.Scene(bg_color=(0.0, 0.0, 0.0, 1.0))
    scene.add(mesh.mesh)
    scene.add(pyrender.PerspectiveCamera(yfov=np.radians(40), aspectRatio=W / H), pose=look_at([0, 0, 2.5], [0, 0, 0]))
    return scene


@pytest.mark.requires_gl
def test_antialiasing_beats_the_plain_render_against_a_supersampled_reference(gl):
    from render.scene import srgb_to_linear, supersample

    scene = _tilted_square_scene()
    reference = supersample(gl, scene, W, H, 4)[..., 0]  # 16 samples per pixel
    edge = (reference > 0) & (reference < 255)  # partly covered pixels: the edges
    assert edge.sum() > 50

    def edge_error(img: np.ndarray) -> float:  # mean error in linear light over the edge pixels
        return float(np.abs(srgb_to_linear(img[..., 0] / 255.0) - srgb_to_linear(reference / 255.0))[edge].mean())

    plain = edge_error(gl.render(scene, W, H, samples=1))
    msaa = edge_error(gl.render(scene, W, H, samples=4))
    ssaa = edge_error(supersample(gl, scene, W, H, 2))
    # by hand: a plain render is 0 or 1 at an edge pixel, off by ~0.25 on average from its true
    # coverage; 4 samples per pixel cut that to ~1/3 or less
    assert plain > 0.15
    assert msaa < 0.5 * plain and ssaa < 0.5 * plain
    # away from the edges all three agree with the reference exactly
    inner = ~edge
    assert np.array_equal(gl.render(scene, W, H, samples=4)[..., 0][inner], reference[inner])


@pytest.mark.requires_gl
def test_textured_quad_renders_its_texture_and_its_alpha_mask(gl):
    from render.parts import MeshPart
    from render.scene import DynamicMesh, look_at

    # a 2 x 2 texture: red, green (top row), blue, transparent (bottom row); glTF UVs, origin top-left
    tex = np.array([[[255, 0, 0, 255], [0, 255, 0, 255]], [[0, 0, 255, 255], [255, 255, 255, 0]]], np.uint8)
    tex = np.repeat(np.repeat(tex, 8, 0), 8, 1)  # 16 x 16 so the mipmaps keep the quadrants
    v = np.array([[-1, 1, 0], [1, 1, 0], [1, -1, 0], [-1, -1, 0]], np.float32)
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32)
    n = np.tile([0, 0, 1.0], (4, 1)).astype(np.float32)
    faces = np.array([[0, 2, 1], [0, 3, 2]], np.int32)
    grey = (0.2, 0.2, 0.2, 1.0)

    def render(mode: str) -> np.ndarray:
        part = MeshPart(slice(0, 4), faces, uv=uv, image=tex, alpha_mode=mode, double_sided=True)
        mesh = DynamicMesh(faces, np.ones((4, 4), np.float32), v, n, parts=[part])
        scene = pyrender.Scene(bg_color=grey)
        scene.add(mesh.mesh)
        scene.add(pyrender.PerspectiveCamera(yfov=np.radians(60), aspectRatio=1.0), pose=look_at([0, 0, 1.6], [0, 0, 0]))
        return gl.render(scene, 48, 48, samples=1)[..., :3].astype(int)

    img = render("MASK")
    q = {"tl": img[14, 14], "tr": img[14, 33], "bl": img[33, 14], "br": img[33, 33]}
    np.testing.assert_allclose(q["tl"], [255, 0, 0], atol=3)  # the image's top-left is the screen's top-left
    np.testing.assert_allclose(q["tr"], [0, 255, 0], atol=3)
    np.testing.assert_allclose(q["bl"], [0, 0, 255], atol=3)
    background = round(255 * 0.2)  # the display-value background, unchanged by the sRGB pipeline
    np.testing.assert_allclose(q["br"], [background] * 3, atol=2)  # alpha 0 cut away by the mask
    opaque = render("OPAQUE")[33, 33]
    np.testing.assert_allclose(opaque, [255, 255, 255], atol=3)  # OPAQUE ignores the texture's alpha


def _hand_pose(at_face: bool) -> np.ndarray:
    """``(1, 21, 3)`` body pose: arms down, or the right hand raised in front of the face."""
    from b2f.motion.skeleton import SMPLX_JOINT_NAMES

    j = {n: SMPLX_JOINT_NAMES.index(n) - 1 for n in ("left_shoulder", "right_shoulder", "right_elbow")}
    pose = np.zeros((1, 21, 3), np.float32)
    pose[0, j["left_shoulder"], 2] = -1.2
    if at_face:  # the arm forward and up: the hand between the close-up camera and the face
        pose[0, j["right_shoulder"], 1] = 1.4
        pose[0, j["right_shoulder"], 2] = -1.2
    else:
        pose[0, j["right_shoulder"], 2] = 1.2
    return pose


@pytest.mark.requires_gl
def test_close_up_camera_sees_the_head_alone_when_a_hand_is_raised_to_the_face(gl_ok):
    from render.compose import project
    from render.motion import BodyMotion, SideSpec
    from render.stimulus import PairRenderer, gl_context

    def insets(at_face: bool, head_only: bool):
        cfg = RenderConfig(width=128, height=128, inset_head_only=head_only, antialias="none")
        body = BodyMotion(np.zeros((1, 3)), _hand_pose(at_face), np.zeros((1, 3)))
        side = SideSpec(body, np.zeros((1, 51), np.float32))
        pair = PairRenderer(side, side, cfg)
        with gl_context(cfg) as gl:
            frame = next(pair.frames(gl)).copy()
        x0, y0, x1, y1 = cfg.inset_box()
        return pair, frame[y0:y1, x0:x1]

    pair, raised = insets(True, True)
    # the clip is what the test says: hand vertices inside the close-up's view, nearer than the face
    m = pair.motions[0]
    av = m.avatar
    names = av.skeleton.names
    hand_joints = [names.index(n) for n in names if any(k in n for k in ("wrist", "index", "thumb", "middle", "ring", "pinky"))]
    v, _ = m.frame(0)
    hand = v[: av.n_body_vertices][np.isin(av.body.joint_of_vertex, hand_joints)]
    cam = pair.inset_poses(0)[0]
    size = pair.config.inset_size
    px = project(hand, cam, pair.config.inset_yfov_deg, size, size)
    in_view = ((px >= 0) & (px < size)).all(axis=1)
    depth = (hand - cam[:3, 3]) @ -cam[:3, 2]
    face_depth = (m.head_center(0) - cam[:3, 3]) @ -cam[:3, 2]
    assert np.mean(in_view & (depth < face_depth)) > 0.2
    # no hand vertex reaches the close-up's mesh ...
    assert not np.any(np.isin(av.body.joint_of_vertex, hand_joints) & av.head_mask[: av.n_body_vertices])
    # ... so its pixels are those of the arms-down clip; with the whole body shown they are not
    _, down = insets(False, True)
    np.testing.assert_array_equal(raised, down)
    _, raised_all = insets(True, False)
    _, down_all = insets(False, False)
    assert np.abs(raised_all.astype(int) - down_all.astype(int)).max() > 60


def test_fitted_body_camera_keeps_raised_hands_in_the_figure_box():
    from b2f.motion.skeleton import SMPLX_JOINT_NAMES
    from render.compose import project
    from render.motion import BodyMotion, SideSpec
    from render.stimulus import PairRenderer

    t = 20
    pose = np.zeros((t, 21, 3), np.float32)
    for side, sign in (("left", -1), ("right", 1)):  # arms from down to straight up over the head
        pose[:, SMPLX_JOINT_NAMES.index(f"{side}_shoulder") - 1, 2] = sign * np.linspace(1.2, -2.9, t)
    trans = np.zeros((t, 3), np.float32)
    trans[:, 0] = np.linspace(0.0, 1.5, t)  # walking sideways: the camera follows the root
    body = BodyMotion(np.zeros((t, 3)), pose, trans)
    cfg = RenderConfig(width=160, height=160)
    pair = PairRenderer(SideSpec(body, np.zeros((t, 51), np.float32)), SideSpec(body, np.zeros((t, 51), np.float32)), cfg)
    m = pair.motions[0]
    x0, y0, x1, y1 = cfg.figure_box()
    for i in range(t):
        px = project(m.positions[i], pair.main_pose(0, i), cfg.camera_yfov_deg, cfg.width, cfg.height)
        assert px[:, 0].min() >= x0 and px[:, 0].max() <= x1, i
        assert px[:, 1].min() >= y0 and px[:, 1].max() <= y1, i
    # the fit is tight: over the clip the joints span most of the box's height (the rest is padding)
    ys = np.concatenate([project(m.positions[i], pair.main_pose(0, i), cfg.camera_yfov_deg, 160, 160)[:, 1] for i in range(t)])
    assert np.ptp(ys) > 0.7 * (y1 - y0)


def test_inset_size_is_one_rule_for_render_and_study_build(tmp_path):
    from render.cli import build_parser
    from study.stimuli.render_settings import render_settings
    from study.stimuli.study_file import load_study_config

    for size in (344, 512, 96):
        toml = tmp_path / f"s{size}.toml"
        toml.write_text(STUDY.format(size=size))
        study_cfg = RenderConfig(**render_settings(load_study_config(toml)))
        args = build_parser().parse_args(["--body", "b.npy", "--face-a", "static", "--face-b", "static",
                                          "--out", "o.mp4", "--size", str(size)])
        render_cfg = RenderConfig.for_size(args.size, args.size)  # what render.cli.render_files builds
        assert study_cfg.inset_box() == render_cfg.inset_box()
        assert study_cfg.inset_size == max(2, 2 * round(176 / 512 * size / 2))  # 34.4 % of the side
    assert RenderConfig(width=344, height=344).inset_size == 118


STUDY = """
[study]
id = "inset"
title = "Inset rule"
[model]
checkpoint = "default"
[clips]
paths = ["c0.npy", "c1.npy", "c2.npy"]
main = 2
duration_s = 2.0
[style]
clip = "c2.npy"
[[experiments]]
preset = "misaligned"
[render]
width = {size}
height = {size}
"""
