"""The coherent cast (``RaycastRenderer(cast_stride=2)``) renders what casting every ray does.

Embree casts every other pixel's ray in x and y, and the pixels between samples that all met
the same triangle take that triangle's plane (their hits interpolated); the rest are cast.
Tolerances against the full cast (``cast_stride=1``): labels and triangles identical, depth
within ``DEPTH_REL`` of itself (float32 rounding, and through a lens the pixel's ray a little
off its cell corners' mean), colour within ``COLOUR_MEAN_ABS`` levels on average (a texel
coordinate near a texel's edge rounding the other way). What the samples can miss is geometry
whose image is narrower than the stride; a post at least ``cast_stride`` pixels wide is never
lost.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from core.camera import CameraIntrinsics
from core.labels import Label
from robots.port import Pose2D
from robots.spec import CameraMount
from sim.render import MAX_DEPTH_M, MIN_DEPTH_M, RaycastRenderer
from sim.scene import build_scene
from sim.textures import build_atlas
from sim.world import World, parse_world

DEPTH_REL = {False: 2e-6, True: 2e-4}
"""Bound on the depth difference of a pixel from the full cast's, relative to the depth: through
a pinhole (float32 rounding) and through the robot's lens at 320x240, whose rays stray from
their cell corners' bilinear mean by up to 0.005 px (0.0023 px at 640x480)."""
COLOUR_MEAN_ABS = 0.05
"""Bound on the mean absolute colour difference (8-bit levels, all pixels and channels)."""

BOXES = """\
bridge:
  deck: {x: 0.0, y: 0.0, length: 12.0, width: 8.0, soffit: 3.0}
  columns:
    - {x: 2.0, y: -1.5, width: 1.0, depth: 1.0}
    - {x: 4.0, y: 1.8, width: 0.8, depth: 1.6, yaw_deg: 30}
clutter:
  - {type: box, x: 1.2, y: 0.6, size: [0.4, 0.3, 0.5], yaw_deg: 20}
  - {type: box, x: 3.0, y: 0.2, size: [0.2, 0.2, 1.2], label: other}
  - {type: cylinder, x: 5.0, y: -0.5, radius: 0.15, height: 0.8}
robot: {x: -2.0, y: 0.0}
"""


def _pair(world: World, K: CameraIntrinsics) -> tuple[RaycastRenderer, RaycastRenderer]:
    """(full cast, coherent cast) of ``world``'s scene through ``K``."""
    mesh, atlas = build_scene(world), build_atlas(world.seed)
    return (
        RaycastRenderer(mesh, atlas, K, threads=1, cast_stride=1),
        RaycastRenderer(mesh, atlas, K, threads=1),
    )


def _cam(x: float, y: float, yaw: float) -> np.ndarray:
    return Pose2D(x, y, yaw).T() @ CameraMount(x_m=0.0, z_m=0.2).T_base_cam()


@pytest.mark.parametrize("lens", [False, True])
def test_coherent_cast_equals_the_full_cast_on_a_scene_with_boxes(lens: bool) -> None:
    """Boxes, columns, a cylinder and the deck from afar, close up and turned, through a
    pinhole and the robot's lens: labels and triangles identical, depth and colour within the
    stated tolerances, and fewer than half of the rays cast (36 % at 640x480 on the survey)."""
    K = CameraIntrinsics.from_hfov(320, 240, math.radians(60))
    if lens:  # the robot's (TurtleBot3Spec.camera_distortion)
        K = replace(K, distortion=(0.13, -0.26, 0.001, 0.001, 0.0))
    full, coherent = _pair(parse_world(BOXES, "boxes.yaml"), K)
    poses = [(-2.0, 0.0, 0.0), (0.6, 0.3, 0.3), (1.0, -0.5, -0.4), (3.5, -2.5, 2.0)]
    for pose in poses:
        T = _cam(*pose)
        rgb1, d1, l1 = full.render(T)
        rgb2, d2, l2 = coherent.render(T)
        assert coherent.rays_cast < 0.5 * full.rays_cast, (pose, coherent.rays_cast)
        np.testing.assert_array_equal(l2, l1)
        both = (d1 > 0) & (d2 > 0)
        np.testing.assert_allclose(d2[both], d1[both], rtol=DEPTH_REL[lens], atol=0)
        # a depth within the tolerance of the sensor's range ends may fall on the other side
        one = np.maximum(d1, d2)[(d1 > 0) != (d2 > 0)]
        ends = np.minimum(np.abs(one / MIN_DEPTH_M - 1), np.abs(one / MAX_DEPTH_M - 1))
        assert np.all(ends <= DEPTH_REL[lens]), (pose, one)
        diff = np.abs(rgb2.astype(np.int16) - rgb1)
        assert diff.mean() < COLOUR_MEAN_ABS, (pose, diff.mean())
        # the triangles themselves
        o, R = T[:3, 3].astype(np.float32), T[:3, :3].astype(np.float32)
        to_cast = coherent._floor(float(o[2]), R)["up"] | coherent._floor_occluders(o, R)
        cast = np.flatnonzero(to_cast)
        t1, p1, _ = (a.copy() for a in full._cast(cast, o, R))
        t2, p2 = (a[cast] for a in coherent._cast_coherent(to_cast, o, R)[:2])
        np.testing.assert_array_equal(p2, p1)
        assert np.array_equal(np.isfinite(t2), np.isfinite(t1))
    full.close()
    coherent.close()


@pytest.mark.parametrize("width_px", [2.05, 3.0])
def test_a_post_as_wide_as_the_stride_is_never_lost(width_px: float) -> None:
    """A square post in front of a wall, its image ``width_px`` wide, at eight sub-pixel
    positions across the sample grid: the coherent cast finds every pixel of it the full cast
    finds (a post at least 2 px wide covers a sample in every row of samples)."""
    K = CameraIntrinsics.from_hfov(160, 120, math.radians(60))
    d = 2.0  # the post's front face, metres ahead of the camera
    w = width_px * d / K.fx
    for k in range(8):
        y = (k / 8.0) * 2.0 * d / K.fx  # shifts the image 0 .. 1.75 px
        text = (
            "bridge:\n  deck: {x: 0.0, y: 0.0, length: 12.0, width: 8.0, soffit: 3.0}\n"
            "  columns:\n    - {x: 5.0, y: 0.0, width: 1.0, depth: 6.0}\n"
            f"clutter:\n  - {{type: box, x: {d + w / 2}, y: {y}, size: [{w}, {w}, 1.5], "
            "label: other}\n"
            "robot: {x: -1.0, y: 0.0}\n"
        )
        full, coherent = _pair(parse_world(text, "post.yaml"), K)
        T = _cam(0.0, 0.0, 0.0)
        _, _, l1 = full.render(T)
        _, _, l2 = coherent.render(T)
        post = l1 == Label.OTHER
        assert post.sum() > 2 * 40, (k, post.sum())  # at least two pixels wide over its rows
        np.testing.assert_array_equal(l2, l1)
        full.close()
        coherent.close()


def test_a_bad_stride_is_one_clear_error() -> None:
    K = CameraIntrinsics.from_hfov(32, 24, math.radians(60))
    world = parse_world(BOXES, "boxes.yaml")
    with pytest.raises(ValueError, match="cast_stride"):
        RaycastRenderer(build_scene(world), build_atlas(world.seed), K, cast_stride=0)
