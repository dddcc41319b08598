"""Baked lighting: sky visibility and soft sun shadows at triangle corners and on the ground.

Light is a factor (1 = nominal exposure) that the renderer multiplies the texture by. It is
computed once per scene by casting occlusion rays (Open3D RaycastingScene): a cosine-weighted
hemisphere for the sky, whose radiance grows towards the sun, and five rays towards the sun.
"""

from __future__ import annotations

import math

import numpy as np

from sim.mesh import GroundLight, SceneMesh

SUN_DIR = np.array([0.527, 0.369, 0.766])
"""Direction towards the sun (unit, world frame)."""
BOUNCE, SKY, SUN = 0.45, 1.5, 0.55
"""Light shares: ground bounce (everywhere), sky (times its visible fraction), direct sun."""
EXPOSURE = 1.3
"""Camera exposure: set for the shade under the deck (sunlit scenery beyond may saturate)."""


def _occlusion_scene(occ: SceneMesh):
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor.from_numpy(np.ascontiguousarray(occ.vertices, dtype=np.float32)),
        o3d.core.Tensor.from_numpy(np.ascontiguousarray(occ.triangles, dtype=np.uint32)),
    )
    return scene


def _light_at(scene, p: np.ndarray, normals: np.ndarray, samples: int) -> np.ndarray:
    """Light factor at points (N,3) with normals (N,3): bounce + sky visibility + soft sun."""
    import open3d as o3d

    k = np.arange(samples) + 0.5
    r = np.sqrt(k / samples)
    phi = k * math.pi * (3 - math.sqrt(5))
    local = np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(1 - r**2)], -1)
    helper = np.where(np.abs(normals[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    t1 = np.cross(helper, normals)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(normals, t1)
    dirs = (
        local[None, :, 0:1] * t1[:, None]
        + local[None, :, 1:2] * t2[:, None]
        + local[None, :, 2:3] * normals[:, None]
    )
    rays = np.concatenate([np.repeat(p[:, None], samples, 1), dirs], -1).reshape(-1, 6)
    hit = scene.cast_rays(o3d.core.Tensor.from_numpy(rays.astype(np.float32)))["t_hit"].numpy()
    # the sky is brighter towards the sun, so faces turned to it get more skylight
    radiance = 0.6 + 0.8 * np.clip(dirs.reshape(-1, 3) @ SUN_DIR, 0, None)
    sky = (np.isinf(hit) * radiance).reshape(-1, samples).mean(1)
    jitter = np.array([[0, 0, 0], [0.03, 0, 0], [-0.03, 0, 0], [0, 0.03, 0], [0, -0.03, 0]])
    sun_dirs = SUN_DIR + jitter
    sun_dirs /= np.linalg.norm(sun_dirs, axis=1, keepdims=True)
    rays = np.concatenate(
        [np.repeat(p[:, None], len(sun_dirs), 1), np.broadcast_to(sun_dirs, (len(p), 5, 3))], -1
    ).reshape(-1, 6)
    hit = scene.cast_rays(o3d.core.Tensor.from_numpy(rays.astype(np.float32)))["t_hit"].numpy()
    sun_vis = np.isinf(hit).reshape(-1, len(sun_dirs)).mean(1)
    cos_sun = np.clip(normals @ SUN_DIR, 0, None)
    return EXPOSURE * (BOUNCE + SKY * sky + SUN * cos_sun * sun_vis)


def bake_ground_light(
    occluders: SceneMesh,
    lo_xy: np.ndarray,
    hi_xy: np.ndarray,
    res_m: float = 0.25,
    samples: int = 24,
) -> GroundLight:
    """Light on the ground plane over a rectangle (beyond it the edge values hold)."""
    scene = _occlusion_scene(occluders)
    xs = np.arange(lo_xy[0], hi_xy[0] + res_m, res_m)
    ys = np.arange(lo_xy[1], hi_xy[1] + res_m, res_m)
    X, Y = np.meshgrid(xs, ys)
    p = np.stack([X.ravel(), Y.ravel(), np.full(X.size, 0.01)], -1)
    n = np.broadcast_to([0.0, 0.0, 1.0], p.shape).copy()
    light = _light_at(scene, p, n, samples).reshape(X.shape).astype(np.float32)
    return GroundLight((float(xs[0]), float(ys[0])), res_m, light)


def bake_lighting(mesh: SceneMesh, occluders: SceneMesh | None = None, samples: int = 24) -> None:
    """Light at every triangle corner: bounce + sky x visible sky + sun x (soft) sun visibility.

    Occlusion rays are cast against ``occluders`` (default: the mesh itself); the result is
    written to ``mesh.corner_light``. Deterministic (fixed sample pattern).
    """
    scene = _occlusion_scene(occluders or mesh)
    v, t = mesh.vertices.astype(np.float64), mesh.triangles
    a, b, c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-12
    corners = np.stack([a, b, c], axis=1).reshape(-1, 3)
    # pull corners slightly inside their triangle so that edges do not leak occlusion
    centroid = np.repeat((a + b + c) / 3, 3, axis=0)
    normals = np.repeat(n, 3, axis=0)
    p = corners + 0.02 * (centroid - corners) + 0.01 * normals
    light = _light_at(scene, p, normals, samples)
    mesh.corner_light = light.reshape(-1, 3).astype(np.float32)
