"""The renderer's fast paths give the full render's pixels (real OSMesa): the main view rendered
as a window around the figure over the empty stage, side B of a one-body pair rendered only where
its face differs from side A, and the contact shadow carried by the floor's shadow texture."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pyrender")

SIZE = 128


def _full(stage, gl, side: int) -> np.ndarray:
    """``side``'s main view rendered whole, the way every view was rendered before the fast paths."""
    stage._shade_floor(gl, side)
    stage._show(side, "main")
    stage.scene.main_camera_node = stage.sides[side].main_camera
    return stage._render(gl, (SIZE, SIZE)).copy()


def _stage(gl, pair, frame: int):
    from render.scene import StageScene

    stage = StageScene(pair.config, textures=gl.textures)
    for m in pair.motions:
        v, n = m.frame(0)
        stage.add_side(m.faces, m.colors, v, n, getattr(m, "double_sided", False),
                       parts=getattr(m, "parts", None), head_mask=getattr(m, "head_mask", None))
    stage.set_stage(pair.stage.heading, pair.stage.floor_y)
    for k, m in enumerate(pair.motions):
        v, n = m.frame(frame)
        stage.set_frame(gl, k, v, n, pair.main_pose(k, frame), pair.inset_poses(k)[frame], pair.shadow_points(k, frame))
    return stage


def _differ(a: np.ndarray, b: np.ndarray) -> float:
    """Fraction of pixels whose colour differs by more than 2 levels."""
    return float((np.abs(a[..., :3].astype(int) - b[..., :3].astype(int)).max(-1) > 2).mean())


@pytest.mark.requires_gl
def test_window_render_and_side_b_like_side_a_equal_the_full_renders(gl_ok) -> None:
    from render.avatar.expressions import expression_weights
    from render.conditions import condition_side
    from render.config import RenderConfig
    from render.motion import demo_body
    from render.stimulus import PairRenderer, gl_context

    t, i = 12, 8
    body = demo_body(t)
    smile = np.tile(expression_weights("surprised"), (t, 1)).astype(np.float32)  # the jaw drops
    cfg = RenderConfig.for_size(SIZE, SIZE)
    pair = PairRenderer(condition_side("aligned", body, smile), condition_side("static", body), cfg)
    with gl_context(cfg) as gl:
        stage = _stage(gl, pair, i)
        root = pair.motions[0].positions[i, 0, [0, 2]]
        a = stage.render_main(gl, 0, root_xz=root)
        full_a = _full(stage, gl, 0)
        assert a.shape == full_a.shape == (SIZE, SIZE, 4)
        assert _differ(a, full_a) < 0.002  # rounding at a few edge pixels at most
        box = stage._changed_box(0, stage.scene.get_pose(stage.sides[0].main_camera))
        assert box is not None and (box[2] - box[0]) * (box[3] - box[1]) < 0.8 * SIZE * SIZE  # a real window
        b = stage.render_main_like(gl, 1, 0, a, root_xz=root)
        full_b = _full(stage, gl, 1)
        assert _differ(b, full_b) < 0.002
        assert _differ(full_a, full_b) > 0.002  # the smile shows in the body view: B is not A's copy
        size = cfg.inset_size
        inset_a = stage.render_inset(gl, 0, size).copy()
        inset_b = stage.render_inset_like(gl, 1, 0, inset_a, size)
        full_inset_b = stage.render_inset(gl, 1, size)
        assert _differ(inset_b, full_inset_b) < 0.002 and _differ(inset_a, full_inset_b) > 0.02  # B's own face
        # and the other way round: side A's open jaw (below the closed chin) is replaced too
        inset_a_like_b = stage.render_inset_like(gl, 0, 1, full_inset_b.copy(), size)
        assert _differ(inset_a_like_b, inset_a) < 0.002
        # one face on both sides: B is A's image itself
        v, n = pair.motions[0].frame(i)
        stage.set_frame(gl, 1, v, n, pair.main_pose(1, i), pair.inset_poses(1)[i], pair.shadow_points(1, i))
        assert np.array_equal(stage.render_main_like(gl, 1, 0, a, root_xz=root), a)


@pytest.mark.requires_gl
def test_contact_shadow_darkens_the_floor_under_the_feet_only(gl_ok) -> None:
    from render.scene import Floor

    floor = Floor((0.7, 0.72, 0.75), strength=0.75)
    feet = np.array([[0.0, 0.9, 0.0], [0.15, 0.0, 0.1], [-0.15, 0.25, -0.1]])  # pelvis; a foot down, one lifted
    light = floor.shadow(np.zeros(2), 0.0, feet)
    e, n = floor.EXTENT, floor.TEXELS

    def at(x: float, z: float) -> float:
        return float(light[int((z + e) / (2 * e) * n), int((x + e) / (2 * e) * n)])

    assert at(0.15, 0.1) < 0.45  # under the planted foot (pelvis blob and foot blob)
    assert at(-0.15, -0.1) > at(0.15, 0.1) + 0.1  # the lifted foot casts less
    assert at(1.2, 1.2) == 1.0 and light[0].min() == light[-1].min() == 1.0  # far away and the border: none
    assert floor.shadow(np.zeros(2), 0.0, None).min() == 1.0


@pytest.mark.requires_gl
@pytest.mark.requires_ffmpeg
def test_a_worker_keeps_one_gl_context_per_thread_across_videos(gl_ok, tmp_path) -> None:
    import threading

    from render.conditions import condition_side
    from render.config import RenderConfig
    from render.motion import demo_body
    from render.stimulus import _Cache, render_pair

    body = demo_body(3)
    left, right = condition_side("aligned", body, np.zeros((3, 51), np.float32)), condition_side("static", body)
    cfg, cache = RenderConfig.for_size(64, 64), _Cache()
    first = render_pair(left, right, tmp_path / "a.mp4", cfg, _cache=cache)
    kept = cache.context(cfg)
    second = render_pair(left, right, tmp_path / "b.mp4", cfg, _cache=cache)
    assert cache.context(cfg) is kept and first.sha256 == second.sha256  # the same context, the same video
    other: list = []
    worker = threading.Thread(target=lambda: other.append((render_pair(left, right, tmp_path / "c.mp4", cfg, _cache=cache),
                                                           cache.context(cfg))))
    worker.start()
    worker.join()
    assert other[0][1] is not kept and other[0][0].sha256 == first.sha256  # another thread: its own context
    assert len(cache.contexts) == 2
    cache.close()
    assert len(cache.contexts) == 1
