"""The world as triangles (for the camera) and primitives (for PyBullet collisions).

``build_scene(world)`` turns a World into a :class:`SceneMesh`: bridge (deck slab, beams, columns,
rails and sleepers), clutter, ground and seeded scenery beyond the bridge (embankment walls,
buildings, trees; class ``nonbridge``) so that views are never a bare void. Every triangle carries
its Tokaido label, a material and a planar texture mapping in world units.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from perception.labels import Label
from sim.textures import MATERIAL_INDEX
from sim.world import Clutter, World, deck_footprint, point_in_polygon

SUN_DIR = np.array([0.527, 0.369, 0.766])
"""Direction towards the sun (unit, world frame)."""
BOUNCE, SKY, SUN = 0.45, 1.5, 0.55
"""Light shares: ground bounce (everywhere), sky (times its visible fraction), direct sun."""
EXPOSURE = 1.3
"""Camera exposure: set for the shade under the deck (sunlit scenery beyond may saturate)."""


@dataclass(frozen=True)
class Primitive:
    """A static collision body: an upright box (size = extents) or cylinder (size = 2r, 2r, h)."""

    kind: str
    center: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw_rad: float
    label: int


@dataclass
class SceneMesh:
    """Triangles of the whole scene with per-triangle render attributes."""

    vertices: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.float32))
    triangles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.int64))
    labels: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint8))
    materials: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    uv_axes: np.ndarray = field(default_factory=lambda: np.zeros((0, 8), np.float32))
    """(T, 8): u = hit . [0:3] + [3], v = hit . [4:7] + [7] (metres on the face plane)."""
    corner_light: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.float32))
    """(T, 3): light factor at each corner (1 = nominal), baked with sky and sun occlusion."""
    primitives: list[Primitive] = field(default_factory=list)
    ground: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    """(T,) True for the ground plane's triangles (the renderer intersects z = 0 analytically)."""
    ground_light: GroundLight | None = None


@dataclass(frozen=True)
class GroundLight:
    """Baked light on the ground plane z = 0: a grid, bilinear lookup, edge values beyond."""

    origin_xy: tuple[float, float]
    res_m: float
    light: np.ndarray
    """(H, W) float32; cell (i, j) centre at origin + (j, i) * res."""


class _Builder:
    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.verts: list[np.ndarray] = []
        self.tris: list[np.ndarray] = []
        self.labels: list[int] = []
        self.mats: list[int] = []
        self.uv: list[np.ndarray] = []
        self.nv = 0
        self.prims: list[Primitive] = []
        self.ground: list[bool] = []

    def add_triangles(
        self,
        v: np.ndarray,
        t: np.ndarray,
        label: int,
        material: str,
        uv: np.ndarray | None = None,
        ground: bool = False,
    ) -> None:
        """Add (V,3) vertices and (T,3) triangles (counter-clockwise seen from outside)."""
        mat = MATERIAL_INDEX[material]
        ou, ov = self.rng.uniform(0.0, 50.0, 2)
        if uv is None:
            a, b, c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
            n = np.cross(b - a, c - a)
            n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-12
            uv = np.zeros((len(t), 8))
            for i, ni in enumerate(n):
                if abs(ni[2]) > 0.9:
                    U, V = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
                else:
                    U = np.cross([0.0, 0.0, 1.0], ni)
                    U /= np.linalg.norm(U)
                    V = np.array([0.0, 0.0, -1.0])
                uv[i] = [*U, ou, *V, ov]
        else:
            uv = uv.copy()
            uv[:, 3] += ou
            uv[:, 7] += ov
        self.verts.append(np.asarray(v, np.float64))
        self.tris.append(np.asarray(t, np.int64) + self.nv)
        self.nv += len(v)
        self.labels += [label] * len(t)
        self.mats += [mat] * len(t)
        self.ground += [ground] * len(t)
        self.uv.append(uv)

    def box(
        self,
        center: tuple[float, float, float],
        size: tuple[float, float, float],
        yaw_rad: float,
        label: int,
        material: str,
        collide: bool = True,
        cell_m: float | None = None,
    ) -> None:
        """An upright box; with ``cell_m`` its side faces are split into cells (for lighting)."""
        sx, sy, sz = (s / 2 for s in size)
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        local = np.array(
            [[x, y, z] for z in (-sz, sz) for y in (-sy, sy) for x in (-sx, sx)], np.float64
        )
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        v = local @ R.T + center
        # vertex index = x + 2y + 4z (bits); faces outward, counter-clockwise
        quads = [
            (1, 3, 7, 5),  # +x
            (0, 4, 6, 2),  # -x
            (2, 6, 7, 3),  # +y
            (0, 1, 5, 4),  # -y
            (4, 5, 7, 6),  # +z
            (0, 2, 3, 1),  # -z
        ]
        if cell_m is None:
            t = []
            for a, b, cc, d in quads:
                t += [(a, b, cc), (a, cc, d)]
            self.add_triangles(v, np.array(t), label, material)
        else:
            verts: list[np.ndarray] = []
            tris: list[tuple[int, int, int]] = []
            for a, b, cc, d in quads:
                # bilinear grid over the quad a-b-cc-d
                P = v[[a, b, cc, d]]
                nu = max(1, int(math.ceil(np.linalg.norm(P[1] - P[0]) / cell_m)))
                nv = max(1, int(math.ceil(np.linalg.norm(P[3] - P[0]) / cell_m)))
                base = int(sum(x.shape[0] for x in verts))
                uu, vv = np.meshgrid(np.linspace(0, 1, nu + 1), np.linspace(0, 1, nv + 1))
                uu, vv = uu.ravel()[:, None], vv.ravel()[:, None]
                g = (
                    (1 - uu) * (1 - vv) * P[0]
                    + uu * (1 - vv) * P[1]
                    + uu * vv * P[2]
                    + (1 - uu) * vv * P[3]
                )
                verts.append(g)
                for j in range(nv):
                    for i in range(nu):
                        q0 = base + j * (nu + 1) + i
                        q1, q3 = q0 + 1, q0 + nu + 1
                        tris += [(q0, q1, q3 + 1), (q0, q3 + 1, q3)]
            self.add_triangles(np.vstack(verts), np.array(tris), label, material)
        if collide:
            cx, cy, cz = center
            ex, ey, ez = size
            self.prims.append(Primitive("box", (cx, cy, cz), (ex, ey, ez), yaw_rad, label))

    def cylinder(
        self,
        x: float,
        y: float,
        z0: float,
        radius: float,
        height: float,
        label: int,
        material: str,
        sides: int = 16,
        collide: bool = True,
    ) -> None:
        a = np.arange(sides) * 2 * math.pi / sides
        ring = np.stack([x + radius * np.cos(a), y + radius * np.sin(a)], axis=-1)
        bottom = np.column_stack([ring, np.full(sides, z0)])
        top = np.column_stack([ring, np.full(sides, z0 + height)])
        v = np.vstack([bottom, top, [[x, y, z0], [x, y, z0 + height]]])
        t, uv = [], []
        chord = 2 * radius * math.sin(math.pi / sides)
        for i in range(sides):
            j = (i + 1) % sides
            t += [(i, j, sides + j), (i, sides + j, sides + i)]
            U = np.array([*(ring[j] - ring[i]) / chord, 0.0])
            off = i * chord - float(np.dot(bottom[i], U))
            uv += [[*U, off, 0, 0, -1, 0]] * 2
        for i in range(sides):
            j = (i + 1) % sides
            t.append((2 * sides + 1, sides + i, sides + j))
            t.append((2 * sides, j, i))
            uv += [[1, 0, 0, 0, 0, 1, 0, 0]] * 2
        self.add_triangles(v, np.array(t), label, material, np.array(uv, np.float64))
        if collide:
            self.prims.append(
                Primitive(
                    "cylinder",
                    (x, y, z0 + height / 2),
                    (2 * radius, 2 * radius, height),
                    0.0,
                    label,
                )
            )

    def canopy(self, x: float, y: float, z: float, r: float) -> None:
        """A low-poly blob of foliage (an irregular octahedron subdivided once)."""
        rng = self.rng
        base = np.array(
            [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float
        )
        faces = [
            (0, 2, 4),
            (2, 1, 4),
            (1, 3, 4),
            (3, 0, 4),
            (2, 0, 5),
            (1, 2, 5),
            (3, 1, 5),
            (0, 3, 5),
        ]
        verts = list(base)
        tris = []
        cache: dict[tuple[int, int], int] = {}

        def mid(i: int, j: int) -> int:
            key = (min(i, j), max(i, j))
            if key not in cache:
                m = verts[i] + verts[j]
                verts.append(m / np.linalg.norm(m))
                cache[key] = len(verts) - 1
            return cache[key]

        for a, b, c in faces:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            tris += [(a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca)]
        v = np.array(verts) * r * rng.uniform(0.8, 1.2, (len(verts), 1)) * [1, 1, 0.8] + [x, y, z]
        self.add_triangles(v, np.array(tris), int(Label.NONBRIDGE), "foliage")

    def finish(self) -> SceneMesh:
        v = np.vstack(self.verts).astype(np.float32)
        t = np.vstack(self.tris)
        return SceneMesh(
            v,
            t,
            np.array(self.labels, np.uint8),
            np.array(self.mats, np.int32),
            np.vstack(self.uv).astype(np.float32),
            np.ones((len(t), 3), np.float32),
            self.prims,
            np.array(self.ground, bool),
        )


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


def add_clutter(b: _Builder, cl: Clutter) -> None:
    material = "crate" if cl.label == Label.NONBRIDGE else "painted"
    if cl.type == "cylinder":
        b.cylinder(cl.x, cl.y, 0.0, cl.size[0] / 2, cl.size[2], cl.label, material)
    else:
        b.box((cl.x, cl.y, cl.size[2] / 2), cl.size, cl.yaw_rad, cl.label, material)


def build_scene(world: World) -> SceneMesh:
    """Triangles and collision primitives of a world (deterministic for its seed)."""
    b = _Builder(np.random.default_rng([world.seed, 7]))
    d = world.deck
    # bridge
    b.box(
        (d.x, d.y, d.soffit + d.thickness / 2),
        (d.length, d.width, d.thickness),
        d.yaw_rad,
        int(Label.SLAB),
        "soffit",
        collide=False,
        cell_m=2.0,
    )
    for beam in world.beams:
        b.box(
            (beam.x, beam.y, d.soffit - beam.depth / 2),
            (beam.length, beam.width, beam.depth),
            beam.yaw_rad,
            int(Label.BEAM),
            "concrete",
            collide=False,
            cell_m=1.0,
        )
    col_mat = "concrete_low" if world.low_texture else "concrete"
    for col in world.columns:
        b.box(
            (col.x, col.y, col.height / 2),
            (col.width, col.depth, col.height),
            col.yaw_rad,
            int(Label.COLUMN),
            col_mat,
            cell_m=0.5,
        )
    if world.rails:
        _rails(b, world)
    for cl in world.clutter:
        add_clutter(b, cl)
    _scenery(b, world)
    mesh = b.finish()
    bake_lighting(mesh)
    pts = deck_footprint(world.deck)
    mesh.ground_light = bake_ground_light(
        mesh, pts.min(0) - GROUND_MARGIN_M, pts.max(0) + GROUND_MARGIN_M
    )
    return mesh


_SCENE_CACHE: dict[str, SceneMesh] = {}


def build_scene_cached(world: World) -> SceneMesh:
    """``build_scene`` memoised per world geometry and seed within the process (do not mutate)."""
    key = repr(dataclasses.replace(world, path=None, faults={}))
    if key not in _SCENE_CACHE:
        if len(_SCENE_CACHE) >= 8:
            _SCENE_CACHE.pop(next(iter(_SCENE_CACHE)))
        _SCENE_CACHE[key] = build_scene(world)
    return _SCENE_CACHE[key]


def _rails(b: _Builder, world: World) -> None:
    d = world.deck
    c, s = math.cos(d.yaw_rad), math.sin(d.yaw_rad)
    top = d.soffit + d.thickness

    def at(lx: float, ly: float) -> tuple[float, float]:
        return d.x + lx * c - ly * s, d.y + lx * s + ly * c

    n = int(d.length / 0.6)
    for i in range(n):
        lx = -d.length / 2 + (i + 0.5) * d.length / n
        x, y = at(lx, 0.0)
        b.box(
            (x, y, top + 0.075), (0.25, 2.4, 0.15), d.yaw_rad, int(Label.SLEEPER), "sleeper", False
        )
    for ly in (-0.75, 0.75):
        x, y = at(0.0, ly)
        b.box(
            (x, y, top + 0.225), (d.length, 0.07, 0.15), d.yaw_rad, int(Label.RAIL), "steel", False
        )


GROUND_MARGIN_M = 14.0
"""The ground's light is baked this far around the deck (beyond, open-sky light holds)."""


def _ground(b: _Builder, world: World) -> None:
    """The ground plane z = 0 as one large quad (rendered analytically, light baked on a grid)."""
    d = world.deck
    e = max(d.length, d.width) / 2 + 90.0
    g = np.array([[-e, -e, 0], [e, -e, 0], [e, e, 0], [-e, e, 0]]) + [d.x, d.y, 0]
    b.add_triangles(
        g, np.array([(0, 1, 2), (0, 2, 3)]), int(Label.NONBRIDGE), "asphalt", ground=True
    )


def _scenery(b: _Builder, world: World) -> None:
    """Ground, embankment walls past the deck ends, buildings and trees around the bridge."""
    d = world.deck
    rng = b.rng
    c, s = math.cos(d.yaw_rad), math.sin(d.yaw_rad)
    R = np.array([[c, -s], [s, c]])
    _ground(b, world)
    nb = int(Label.NONBRIDGE)
    # embankment walls beyond the deck ends (2.5 m gap), as wide as the deck plus margins
    for sign in (-1, 1):
        lx = sign * (d.length / 2 + 2.5 + 3.0)
        x, y = R @ [lx, 0.0] + [d.x, d.y]
        b.box(
            (x, y, (d.soffit + d.thickness) / 2),
            (6.0, d.width + 16.0, d.soffit + d.thickness),
            d.yaw_rad,
            nb,
            "embankment",
        )
    centre = np.array([d.x, d.y])
    half = np.array([d.length / 2 + 8.5, d.width / 2 + 7.0])

    def free(p: np.ndarray, r: float) -> bool:
        q = R.T @ (p - centre)
        return bool(np.any(np.abs(q) > half + r))

    # buildings in two rows along the sides
    for side in (-1, 1):
        lx = -d.length / 2 - 10.0
        while lx < d.length / 2 + 10.0:
            w = rng.uniform(6.0, 12.0)
            depth = rng.uniform(6.0, 10.0)
            h = rng.uniform(6.0, 18.0)
            ly = side * (d.width / 2 + rng.uniform(14.0, 22.0) + depth / 2)
            x, y = R @ [lx + w / 2, ly] + centre
            b.box((x, y, h / 2), (w, depth, h), d.yaw_rad + rng.uniform(-0.1, 0.1), nb, "facade")
            lx += w + rng.uniform(1.0, 5.0)
    # trees scattered between the bridge and the buildings
    n_trees = 0
    tries = 0
    while n_trees < 26 and tries < 400:
        tries += 1
        lx = rng.uniform(-d.length / 2 - 12.0, d.length / 2 + 12.0)
        ly = rng.choice([-1, 1]) * rng.uniform(d.width / 2 + 7.5, d.width / 2 + 13.0)
        p = R @ [lx, ly] + centre
        if not free(p, 0.5) or point_in_polygon(p, deck_footprint(world.deck)):
            continue
        h = rng.uniform(2.0, 3.5)
        b.cylinder(float(p[0]), float(p[1]), 0.0, rng.uniform(0.12, 0.22), h, nb, "bark", sides=8)
        b.canopy(float(p[0]), float(p[1]), h + 1.0, rng.uniform(1.4, 2.4))
        n_trees += 1
