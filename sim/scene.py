"""The world as triangles (for the camera) and primitives (for PyBullet collisions).

``build_scene(world)`` turns a World into a :class:`SceneMesh`: bridge (deck slab, beams, columns,
rails and sleepers), clutter, ground and seeded scenery beyond the bridge (embankment walls,
buildings, trees; class ``nonbridge``) so that views are never a bare void. Every triangle carries
its Tokaido label, a material and a planar texture mapping in world units.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from core.labels import Label
from sim.geometry import polygon_gap
from sim.lighting import bake_ground_light, bake_lighting
from sim.mesh import GroundLight, Primitive, SceneMesh
from sim.textures import MATERIAL_INDEX
from sim.world import (
    Clutter,
    World,
    circle_polygon,
    clutter_footprint,
    deck_footprint,
    point_in_polygon,
    rect_corners,
)

__all__ = [
    "GroundLight",
    "Primitive",
    "SceneMesh",
    "add_clutter",
    "bake_lighting",
    "build_scene",
    "build_scene_cached",
]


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

    def round_column(
        self,
        x: float,
        y: float,
        radius: float,
        height: float,
        label: int,
        material: str,
        cell_m: float = 0.5,
        sag_m: float = 0.003,
    ) -> None:
        """An upright cylinder standing on the floor, as a column: enough sides that a chord
        strays at most ``sag_m`` from the circle (at least 32), its side split into rings
        ``cell_m`` high (for lighting, like a box column's cells), the texture wrapped around
        it in metres of arc; a top cap, no bottom; a PyBullet cylinder for collisions."""
        sides = max(32, int(math.ceil(math.pi / math.acos(max(1.0 - sag_m / radius, -1.0)))))
        rings = max(1, int(math.ceil(height / cell_m)))
        a = np.arange(sides) * 2 * math.pi / sides
        ring = np.stack([x + radius * np.cos(a), y + radius * np.sin(a)], axis=-1)
        zs = np.linspace(0.0, height, rings + 1)
        v = np.vstack([np.column_stack([ring, np.full(sides, z)]) for z in zs] + [[[x, y, height]]])
        chord = 2 * radius * math.sin(math.pi / sides)
        t, uv = [], []
        for i in range(sides):
            j = (i + 1) % sides
            U = np.array([*(ring[j] - ring[i]) / chord, 0.0])
            off = i * chord - float(np.dot([*ring[i], 0.0], U))
            for k in range(rings):
                lo, hi = k * sides, (k + 1) * sides
                t += [(lo + i, lo + j, hi + j), (lo + i, hi + j, hi + i)]
                uv += [[*U, off, 0, 0, -1, 0]] * 2
        top, apex = rings * sides, len(v) - 1
        for i in range(sides):
            t.append((apex, top + i, top + (i + 1) % sides))
            uv.append([1, 0, 0, 0, 0, 1, 0, 0])
        self.add_triangles(v, np.array(t), label, material, np.array(uv, np.float64))
        self.prims.append(
            Primitive("cylinder", (x, y, height / 2), (2 * radius, 2 * radius, height), 0.0, label)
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
        if col.round:
            b.round_column(col.x, col.y, col.radius, col.height, int(Label.COLUMN), col_mat)
            continue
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
    # what the world file places (clutter, robot start): generated scenery keeps clear of it
    centre = np.array([d.x, d.y])
    keep_clear = [clutter_footprint(cl) for cl in world.clutter]
    keep_clear.append(circle_polygon(world.robot.x, world.robot.y, 0.5))

    def clear_of_world(poly: np.ndarray, margin_m: float = 1.0) -> bool:
        return all(polygon_gap(poly, k) >= margin_m for k in keep_clear)

    # embankment walls beyond the deck ends (2.5 m gap or more), as wide as the deck + margins
    for sign in (-1, 1):
        gap = 2.5
        while True:
            lx = sign * (d.length / 2 + gap + 3.0)
            x, y = R @ [lx, 0.0] + centre
            wall = rect_corners(x, y, 6.0, d.width + 16.0, d.yaw_rad)
            if clear_of_world(wall) or gap > 60.0:
                break
            gap += 1.0
        b.box(
            (x, y, (d.soffit + d.thickness) / 2),
            (6.0, d.width + 16.0, d.soffit + d.thickness),
            d.yaw_rad,
            nb,
            "embankment",
        )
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
            yaw = d.yaw_rad + rng.uniform(-0.1, 0.1)
            if clear_of_world(rect_corners(x, y, w, depth, yaw)):
                b.box((x, y, h / 2), (w, depth, h), yaw, nb, "facade")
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
        if not clear_of_world(circle_polygon(float(p[0]), float(p[1]), 0.3)):
            continue
        h = rng.uniform(2.0, 3.5)
        b.cylinder(float(p[0]), float(p[1]), 0.0, rng.uniform(0.12, 0.22), h, nb, "bark", sides=8)
        b.canopy(float(p[0]), float(p[1]), h + 1.0, rng.uniform(1.4, 2.4))
        n_trees += 1
