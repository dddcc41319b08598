"""Textures (tiling, scale, low-texture variant), baked light and the ray-cast camera."""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.camera import CameraIntrinsics
from core.labels import Label
from robots.port import Pose2D
from robots.spec import CameraMount
from sim.lighting import EXPOSURE
from sim.render import RaycastRenderer
from sim.scene import build_scene, build_scene_cached
from sim.textures import MATERIAL_INDEX, TILE, build_atlas
from sim.world import load_world, parse_world


def _tile(atlas, name: str, level: int = 0) -> np.ndarray:
    mi = MATERIAL_INDEX[name]
    size = TILE >> level
    start = atlas.offsets[mi, level]
    flat = atlas.texels[start : start + size * size].view(np.uint8).reshape(size, size, 4)
    return flat[..., :3].astype(np.float64)


def test_atlas_deterministic_and_tileable() -> None:
    a, b = build_atlas(0), build_atlas(0)
    assert a is b  # cached per seed
    other = build_atlas(1)
    assert not np.array_equal(_tile(a, "concrete"), _tile(other, "concrete"))
    t = _tile(a, "concrete").mean(-1)
    # seamless: the jump across the wrap is like the jump between any neighbouring columns
    wrap = np.abs(t[:, 0] - t[:, -1]).mean()
    inner = np.abs(np.diff(t, axis=1)).mean()
    assert wrap < 2.0 * inner


def test_low_texture_concrete_is_nearly_uniform() -> None:
    a = build_atlas(0)
    normal = _tile(a, "concrete").mean(-1)
    low = _tile(a, "concrete_low").mean(-1)
    assert low.std() < 0.25 * normal.std()
    # fine detail (texel-to-texel) is what ORB sees
    assert np.abs(np.diff(low, axis=1)).mean() < 0.2 * np.abs(np.diff(normal, axis=1)).mean()


def test_mip_levels_halve() -> None:
    a = build_atlas(0)
    l0, l1 = _tile(a, "asphalt", 0), _tile(a, "asphalt", 1)
    assert l1.shape[0] == l0.shape[0] // 2
    np.testing.assert_allclose(l1.mean(), l0.mean(), atol=1.0)
    assert l1.std() < l0.std()


def test_ground_is_darker_under_the_deck() -> None:
    mesh = build_scene_cached(load_world("viaduct_2"))
    gl = mesh.ground_light
    assert gl is not None

    def light_at(x: float, y: float) -> float:
        j = int(round((x - gl.origin_xy[0]) / gl.res_m))
        i = int(round((y - gl.origin_xy[1]) / gl.res_m))
        return float(gl.light[i, j])

    under, open_ = light_at(0.0, 0.0), light_at(0.0, -12.0)
    assert under < 0.7 * open_
    assert open_ > EXPOSURE  # open sky and sun


def test_renderer_scale_texture_and_labels() -> None:
    """A 1 m wide face seen from 1.5 m covers fx * 1 / 1.5 pixels; labels match the geometry."""
    world = load_world("viaduct_2")
    K = CameraIntrinsics.from_hfov(128, 96, math.radians(60))
    r = RaycastRenderer(build_scene_cached(world), build_atlas(world.seed), K, threads=2)
    try:
        col = world.columns[0]  # C1 at (3, -2.5), 1 x 1 m; look at its -x face (x = 2.5)
        T = Pose2D(col.x - 0.5 - 1.5, col.y, 0.0).T() @ CameraMount(x_m=0.0).T_base_cam()
        rgb, depth, labels = r.render(T)
        row = labels[48]
        width_px = int((row == Label.COLUMN).sum())
        assert width_px == pytest.approx(K.fx / 1.5, abs=2)
        np.testing.assert_allclose(depth[48][row == Label.COLUMN], 1.5, atol=1e-4)
        assert rgb[labels == Label.COLUMN].std() > 5  # textured, not flat
        r.threads = 1
        rgb1, depth1, labels1 = r.render(T)
        assert np.array_equal(rgb, rgb1) and np.array_equal(depth, depth1)
    finally:
        r.close()


def test_scenery_keeps_clear_of_the_world_file() -> None:
    """A robot started just past the deck's end is not inside the generated embankment wall."""
    from sim.geometry import circle_polygon, polygon_gap, rect_corners
    from sim.scene import build_scene
    from sim.world import parse_world

    text = (
        "bridge:\n  deck: {x: 0.0, y: 0.0, length: 10.0, width: 6.0, soffit: 4.0}\n"
        "  columns:\n    - {x: 0.0, y: 0.0, width: 1.0, depth: 1.0}\n"
        "robot: {x: 9.0, y: 0.0}\n"
    )
    mesh = build_scene(parse_world(text, "t.yaml"))
    robot = circle_polygon(9.0, 0.0, 0.5)
    for prim in mesh.primitives:
        if prim.kind == "box":
            poly = rect_corners(
                prim.center[0], prim.center[1], prim.size[0], prim.size[1], prim.yaw_rad
            )
        else:
            poly = circle_polygon(prim.center[0], prim.center[1], prim.size[0] / 2)
        assert polygon_gap(poly, robot) >= 1.0 - 1e-9 or prim.label == Label.COLUMN


def test_floor_samples_integrate_the_pixel_like_a_supersampled_camera() -> None:
    """The floor ahead, seen at a grazing angle, aliases with one ray per pixel; the floor's
    sub-pixel samples bring it nearer to what a camera pixel integrates (an 8x8 supersampled,
    box-filtered render), leave depth and labels as they were, and a bad sample count is one
    clear error. (One ray: 4.5 grey levels off on the far floor, 3.0 near; 1x4 samples: 3.3, 2.0.)"""
    import cv2

    world = load_world("viaduct_2")
    mesh, atlas = build_scene_cached(world), build_atlas(world.seed)
    K = CameraIntrinsics.from_hfov(160, 120, math.radians(60))
    K8 = CameraIntrinsics.from_hfov(8 * 160, 8 * 120, math.radians(60))
    start = world.robot
    T = Pose2D(start.x, start.y, 0.0).T() @ CameraMount(x_m=0.0, z_m=0.2).T_base_cam()
    one, one_d, one_l = RaycastRenderer(mesh, atlas, K, 1, ground_samples=(1, 1)).render(T)
    aa, aa_d, aa_l = RaycastRenderer(mesh, atlas, K, 1).render(T)
    hi, _, _ = RaycastRenderer(mesh, atlas, K8, 2, ground_samples=(1, 1)).render(T)
    ref = cv2.resize(hi, (K.width, K.height), interpolation=cv2.INTER_AREA).astype(float)
    floor = one_l == Label.NONBRIDGE
    far = floor & (one_d > 2.0)  # the grazing part
    assert far.sum() > 500
    for part in (far, floor & ~far):
        err_one = np.abs(one.astype(float) - ref).mean(-1)[part].mean()
        err_aa = np.abs(aa.astype(float) - ref).mean(-1)[part].mean()
        assert err_aa < 0.85 * err_one, (err_aa, err_one)
    np.testing.assert_array_equal(aa_d, one_d)
    np.testing.assert_array_equal(aa_l, one_l)
    np.testing.assert_array_equal(aa[~floor], one[~floor])  # only the floor is sampled more
    with pytest.raises(ValueError, match="ground_samples"):
        RaycastRenderer(mesh, atlas, K, 1, ground_samples=(0, 4))


def test_grazing_faces_are_sampled_along_their_footprint_like_a_supersampled_camera() -> None:
    """A column face seen edge-on (7-10 degrees, 2.5-3.5 m ahead) is a strip a few pixels wide
    and many texels long: one ray per pixel aliases there as on the floor. The slant samples
    bring it near an 8x8 supersampled render (5.1 grey levels off with one ray, 3.0 with four
    samples), leave the face seen square-on, depth and labels as they were, and a bad count is
    one clear error."""
    import cv2

    text = (
        "bridge:\n  deck: {x: 0.0, y: 0.0, length: 10.0, width: 6.0, soffit: 4.0}\n"
        "  columns:\n    - {x: 0.0, y: 0.0, width: 1.0, depth: 1.0}\n"
        "robot: {x: -3.0, y: 0.9}\n"
    )
    world = parse_world(text, "t.yaml")
    mesh, atlas = build_scene(world), build_atlas(world.seed)
    K = CameraIntrinsics.from_hfov(160, 120, math.radians(60))
    K8 = CameraIntrinsics.from_hfov(8 * 160, 8 * 120, math.radians(60))
    T = Pose2D(-3.0, 0.9, 0.0).T() @ CameraMount(x_m=0.0, z_m=0.4).T_base_cam()
    one, one_d, one_l = RaycastRenderer(mesh, atlas, K, 1, slant_samples=1).render(T)
    aa, aa_d, aa_l = RaycastRenderer(mesh, atlas, K, 1).render(T)
    hi, _, _ = RaycastRenderer(mesh, atlas, K8, 2, slant_samples=1).render(T)
    ref = cv2.resize(hi, (K.width, K.height), interpolation=cv2.INTER_AREA).astype(float)
    column = one_l == Label.COLUMN
    # the side face: column pixels whose depth grows fast across the image's rows
    grazing = np.zeros_like(column)
    grazing[:, 1:] = column[:, 1:] & column[:, :-1] & (np.abs(np.diff(one_d, axis=1)) > 0.05)
    assert grazing.sum() > 300
    err_one = np.abs(one.astype(float) - ref).mean(-1)[grazing].mean()
    err_aa = np.abs(aa.astype(float) - ref).mean(-1)[grazing].mean()
    assert err_aa < 0.75 * err_one, (err_aa, err_one)
    np.testing.assert_array_equal(aa_d, one_d)
    np.testing.assert_array_equal(aa_l, one_l)
    front = column & ~grazing & (np.abs(np.gradient(one_d, axis=1)) < 0.01)
    assert front.sum() > 1000
    np.testing.assert_array_equal(aa[front], one[front])  # the face seen square-on: one ray
    with pytest.raises(ValueError, match="slant_samples"):
        RaycastRenderer(mesh, atlas, K, 1, slant_samples=0)
