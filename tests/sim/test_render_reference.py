"""The fast paths of the ray-cast camera render what the plain one did.

The renderer casts only the rays the analytic floor cannot answer, caches what depends on the
camera's height and tilt alone, and computes texture coordinates with fewer float32 operations.
Tolerances, on survey poses of viaduct_6 at 640x480 through the robot's distorted lens, against
the renderer of ``REFERENCE`` (before that work): labels identical, depth within
``DEPTH_ABS_M`` (the coherent cast meets most triangles by ray-plane intersection rather than
by Embree: float32 rounding, ``tests/sim/test_render_coherent.py``), colour within
``COLOUR_MEAN_ABS`` grey levels on average with at most ``COLOUR_CHANGED`` of the pixels
different at all (a texel coordinate rounded the other way: float32 carries 1/128 texel at the
texel bias, so a sample near a texel edge can land on its neighbour).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tarfile
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest

from core.camera import CameraIntrinsics
from core.labels import Label
from robots.port import Pose2D
from robots.spec import CameraMount
from sim.mesh import SceneMesh
from sim.render import RaycastRenderer
from sim.robot import SimRobot
from sim.survey import auto_survey_path
from sim.textures import MATERIAL_INDEX, build_atlas
from sim.world import load_world, parse_world

REFERENCE = "3316a76"
"""The commit whose renderer the fast paths are held to (the plain cast of every ray)."""
DEPTH_ABS_M = 1e-4
"""Bound on the depth difference (m) of a pixel."""
COLOUR_MEAN_ABS = 0.1
"""Bound on the mean absolute colour difference (8-bit levels, over all pixels and channels)."""
COLOUR_CHANGED = 0.02
"""Bound on the share of pixels whose colour differs at all."""

ROOT = Path(__file__).resolve().parents[2]


def _survey_poses(world_name: str, n: int) -> list[tuple[float, float, float]]:
    """``n`` poses spread over the auto survey path's waypoints, heading to the next one."""
    path = auto_survey_path(load_world(world_name))
    out = []
    for i in np.linspace(0, len(path) - 2, n).astype(int):
        w, nxt = path[i], path[i + 1]
        yaw = w.yaw if w.yaw is not None else math.atan2(nxt.y - w.y, nxt.x - w.x)
        out.append((w.x, w.y, yaw))
    return out


_RENDER = r"""
import json, sys
import numpy as np
from core.camera import CameraIntrinsics
from core.labels import Label
from robots.port import Pose2D
from robots.spec import CameraMount
from sim.mesh import SceneMesh
from sim.render import RaycastRenderer
from sim.robot import SimRobot
poses = json.loads(sys.argv[1])
robot = SimRobot("viaduct_6")
robot.render(Pose2D(*poses[0]))  # builds the renderer
out = {}
for i, p in enumerate(poses):
    rgb, depth, labels = robot._renderer.render(Pose2D(*p).T() @ robot.T_base_cam_at(0.0))
    out[f"rgb{i}"], out[f"depth{i}"], out[f"labels{i}"] = rgb, depth, labels
np.savez(sys.argv[2], **out)
"""


def _reference_frames(poses: list, tmp: Path) -> dict[str, np.ndarray]:
    """The clean frames ``REFERENCE``'s tree renders at ``poses`` (a fresh process)."""
    ok = subprocess.run(
        ["git", "cat-file", "-e", f"{REFERENCE}^{{commit}}"], cwd=ROOT, capture_output=True
    )
    if ok.returncode != 0:
        pytest.skip(f"commit {REFERENCE} is not in this checkout (a shallow clone?)")
    tar = tmp / "ref.tar"
    with open(tar, "wb") as fh:
        subprocess.run(
            ["git", "archive", REFERENCE, "core", "robots", "sim"], cwd=ROOT, stdout=fh, check=True
        )
    with tarfile.open(tar) as t:
        t.extractall(tmp / "tree", filter="data")
    out = tmp / "ref.npz"
    subprocess.run(
        [sys.executable, "-c", _RENDER, json.dumps(poses), str(out)],
        cwd=tmp / "tree",
        env={**os.environ, "PYTHONPATH": str(tmp / "tree")},
        check=True,
        capture_output=True,
    )
    return dict(np.load(out))


@pytest.mark.slow
def test_frames_equal_the_plain_renderers_within_the_stated_tolerance(tmp_path) -> None:
    poses = _survey_poses("viaduct_6", 3)
    ref = _reference_frames(poses, tmp_path)
    robot = SimRobot("viaduct_6")
    try:
        robot.render(Pose2D(*poses[0]))
        for i, p in enumerate(poses):
            rgb, depth, labels = robot._renderer.render(Pose2D(*p).T() @ robot.T_base_cam_at(0.0))
            np.testing.assert_allclose(depth, ref[f"depth{i}"], rtol=0, atol=DEPTH_ABS_M)
            np.testing.assert_array_equal(labels, ref[f"labels{i}"])
            diff = np.abs(rgb.astype(np.int16) - ref[f"rgb{i}"])
            assert diff.mean() < COLOUR_MEAN_ABS, (i, diff.mean())
            assert diff.any(-1).mean() < COLOUR_CHANGED, (i, diff.any(-1).mean())
    finally:
        robot.close()


def _floor_rays_stopped_first(r, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(floor rays, those a triangle stops before the floor) of pose ``T``, by casting every
    ray of the image against the whole scene."""
    o = T[:3, 3]
    d = r.dirs_cam @ T[:3, :3].T
    rays = np.concatenate([np.broadcast_to(o, d.shape), d], 1).astype(np.float32)
    t = r.scene.cast_rays(o3d.core.Tensor.from_numpy(rays))["t_hit"].numpy()
    down = d[:, 2] < 0
    tg = np.where(down, -o[2] / np.where(down, d[:, 2], -1.0), np.inf)
    return down, down & (t <= tg)


def test_floor_rays_left_uncast_meet_the_floor_first() -> None:
    """Every floor ray a triangle stops first is cast (survey poses, a camera pressed against
    a column, whose triangles cross the camera's plane, and a low box beside it), and the
    cull leaves most floor rays to the analytic floor."""
    text = (
        "bridge:\n  deck: {x: 0.0, y: 0.0, length: 10.0, width: 6.0, soffit: 4.0}\n"
        "  columns:\n    - {x: 0.0, y: 0.0, width: 1.0, depth: 1.0}\n"
        "clutter:\n  - {type: box, x: -1.0, y: 1.2, size: [0.4, 0.4, 0.1], label: nonbridge}\n"
        "robot: {x: -3.0, y: 0.0}\n"
    )
    cases = [(load_world("viaduct_6"), p) for p in _survey_poses("viaduct_6", 4)]
    small = parse_world(text, "t.yaml")
    # beside a face, looking along it: its triangles reach from behind the camera to ahead
    cases += [(small, (-0.3, -0.58, 0.0)), (small, (0.3, 0.6, math.pi)), (small, (-2.0, 1.2, 0.0))]
    for world, pose in cases:
        robot = SimRobot(world, width=160, height=120)
        try:
            robot.render(Pose2D(*pose))
            r = robot._renderer
            T = Pose2D(*pose).T() @ robot.T_base_cam_at(0.0)
            floor, stopped = _floor_rays_stopped_first(r, T)
            mask = r._floor_occluders(T[:3, 3].astype(np.float32), T[:3, :3].astype(np.float32))
            assert not np.any(stopped & ~mask), (world.name, pose)
            if world.name == "viaduct-6":
                assert (mask & floor).sum() < 0.5 * floor.sum()
        finally:
            robot.close()


def test_a_triangle_from_behind_the_camera_to_ahead_is_bounded_where_it_is_ahead() -> None:
    """One upright triangle beside the camera, from 1 m behind its plane to 1 m ahead, is all
    that is in the world: the floor rays it stops are those the bound marks, though only one of
    its corners is in front (the bound takes its edges' crossings of the camera's plane)."""
    v = np.array([[-1.0, 0.3, 0.0], [1.0, 0.3, 0.0], [-1.0, 0.3, 0.5]], np.float32)
    mesh = SceneMesh(
        vertices=v,
        triangles=np.array([[0, 1, 2]]),
        labels=np.array([Label.NONBRIDGE], np.uint8),
        materials=np.array([MATERIAL_INDEX["crate"]], np.int32),
        uv_axes=np.array([[1, 0, 0, 0, 0, 0, -1, 0]], np.float32),
        corner_light=np.ones((1, 3), np.float32),
    )
    K = CameraIntrinsics.from_hfov(160, 120, math.radians(60))
    r = RaycastRenderer(mesh, build_atlas(0), K, threads=1)
    T = Pose2D(0.0, 0.0, 0.0).T() @ CameraMount(x_m=0.0, z_m=0.2).T_base_cam()
    floor, stopped = _floor_rays_stopped_first(r, T)
    assert stopped.sum() > 500
    mask = r._floor_occluders(T[:3, 3].astype(np.float32), T[:3, :3].astype(np.float32))
    assert not np.any(stopped & ~mask)
    # a bound, not the whole floor: the triangle is left of the camera, the right half is free
    assert not mask.reshape(K.height, K.width)[:, K.width // 2 + 8 :].any()
    _, _, labels = r.render(T)
    assert np.array_equal(labels.ravel()[floor] == Label.NONBRIDGE, floor[floor])
