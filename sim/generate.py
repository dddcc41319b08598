"""Generated worlds (issue 29): bridges nobody tuned for, drawn from documented ranges, each
labelled with which of its true faces a robot can reach.

``generate_world(seed)`` returns the mapping of a world file (``world_yaml`` writes it;
``bridge-inspect sim generate`` does both). The same seed always gives the same world. Every draw
is validated by ``sim.world.parse_world``; a draw the loader rejects, or one where no face is
reachable, is redrawn from the same random stream (so still deterministic).

Ranges (``Ranges``; ``Ranges.lab()`` for a 1/3-scale laboratory specimen, ``--lab``):

| what | default | lab |
|---|---|---|
| columns | 2-12, in one row, two rows or irregular | 2-6, one or two rows |
| section (width, depth) | 0.25-2 m, aspect <= 2.5, square with p 0.4 | 0.25-0.4 m, aspect <= 1.5 |
| round sections (diameter = the smaller side drawn) | p 0.3 per column | p 0.25 per column |
| clear gap between columns | footprint diameter + 2 stand-offs, plus 0-3 m (0-0.3 m with p 0.25) | plus 0-1.5 m |
| skew (columns and pier lines against the deck axis; irregular: +-20 deg more, clipped) | 0-45 deg either way | 0-20 deg |
| deck heading in the world | any | any |
| soffit | 1.5-6 m | 1.8-2.2 m |
| beams (one per pier line) | p 0.7, depth 0.2-1 m (bottom >= 1 m above the floor) | always, 0.15-0.3 m |
| walls (long boxes beside a face) | 0-2, 0.2-2.5 m from the face | 0-1, 1-2 m |
| clutter (boxes, posts) near columns | 0-6, 0.2-2 m from a column | 1-4 (furniture), 1-2 m |
| robot | Burger or Waffle Pi | Waffle Pi |
| stand-off | 0.4-1.0 m (0.05 m steps) | 0.4 m |
| low-texture columns | p 0.15 | never |
| camera | 640x480, 60 deg, 30 Hz | 640x480, 60 deg, 15 Hz (RealSense in the lab) |

Round columns (``shape: round``): the layout is drawn with rectangles as above, then each column
turns round with chance ``round_p`` (from a stream of its own, so the layout of a seed is the
one version 1 drew); its diameter is the smaller side of its rectangle, so it stays inside the
footprint the spacing was drawn for. Its quadrant views are oriented along the robot's start
heading (``yaw_deg`` = the start yaw): a circle has no axes, and the mission's map takes a round
column's quadrants along its own axes, which start at the robot's heading.

Reachability: every generated world carries ``reachability:`` labels, per true face whether a
collision-free goal exists for its robot at its stand-off (``sim.reachability``, which also reads
them back: ``read_reachability``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
import yaml

from sim.geometry import circle_polygon, polygon_gap, rect_corners
from sim.reachability import (
    WORKSPACE_MARGIN_M,
    FaceReach,
    Reachability,
    face_reachability,
    footprint_radius,
    read_reachability,
)
from sim.world import WorldError, parse_world

__all__ = [
    "GENERATOR_VERSION",
    "WORKSPACE_MARGIN_M",
    "FaceReach",
    "Ranges",
    "Reachability",
    "face_reachability",
    "generate_world",
    "ranges_for",
    "read_reachability",
    "world_yaml",
]

START_CLEARANCE_M = 0.3
"""Room kept between the robot's footprint at its start and any body."""
GENERATOR_VERSION = 2
"""Bumped whenever the same seed would draw a different world (2: round sections)."""
_LAYOUT_STREAM = 1
"""Seeds the layout's random stream: version 1's, kept so that version 2 only adds shapes."""


@dataclass(frozen=True)
class Ranges:
    """What a generated world is drawn from; intervals are (low, high), inclusive."""

    columns: tuple[int, int] = (2, 12)
    """Number of columns."""
    layouts: tuple[str, ...] = ("one_row", "two_rows", "irregular")
    """Layouts drawn with equal chance: pier lines of one column, of two, or scattered."""
    section_m: tuple[float, float] = (0.25, 2.0)
    """Width and depth of a column section, metres."""
    max_aspect: float = 2.5
    """Largest depth/width ratio of a section."""
    square_p: float = 0.4
    """Chance that a section is square."""
    round_p: float = 0.3
    """Chance that a column is round (diameter: the smaller side of its drawn section)."""
    extra_gap_m: tuple[float, float] = (0.0, 3.0)
    """Clear gap between neighbouring columns beyond the minimum (footprint diameter plus two
    stand-offs), metres."""
    cramped_p: float = 0.25
    """Chance that a gap's extra is only 0-0.3 m (cramped worlds)."""
    skew_deg: tuple[float, float] = (0.0, 45.0)
    """Magnitude of the columns' and pier lines' yaw against the deck axis; sign drawn."""
    soffit_m: tuple[float, float] = (1.5, 6.0)
    """Height of the deck's underside."""
    beams_p: float = 0.7
    """Chance that the deck has a transverse beam over every pier line."""
    beam_depth_m: tuple[float, float] = (0.2, 1.0)
    """Beam depth (capped so that its bottom stays 1 m above the floor)."""
    rails_p: float = 0.5
    """Chance of rails and sleepers on the deck."""
    walls: tuple[int, int] = (0, 2)
    """Number of walls (long thin boxes) parallel to a face of a column."""
    wall_gap_m: tuple[float, float] = (0.2, 2.5)
    """Clear distance from that face to the wall: closer than stand-off + footprint radius
    blocks the face's goal."""
    clutter: tuple[int, int] = (0, 6)
    """Number of clutter bodies (boxes: nonbridge, posts: nonstructural) near columns."""
    clutter_gap_m: tuple[float, float] = (0.2, 2.0)
    """Clear distance from a clutter body to the column it is placed by."""
    standoff_m: tuple[float, float] = (0.4, 1.0)
    """Imaging stand-off the world is labelled for (0.05 m steps)."""
    robots: tuple[str, ...] = ("burger", "waffle_pi")
    """TurtleBot3 models drawn from."""
    low_texture_p: float = 0.15
    """Chance of nearly uniform column textures (the paper's hard case)."""
    camera_rate_hz: float = 30.0
    """Camera frame rate written to the world."""

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in ("layouts", "robots"):
                if not v:
                    raise ValueError(f"Ranges.{f.name}: name at least one")
            elif isinstance(v, tuple) and not v[0] <= v[1]:
                raise ValueError(f"Ranges.{f.name} {v}: low is above high")
            elif f.name.endswith("_p") and not 0.0 <= v <= 1.0:
                raise ValueError(f"Ranges.{f.name} {v}: a chance is between 0 and 1")
        bad = set(self.layouts) - {"one_row", "two_rows", "irregular"}
        if bad:
            raise ValueError(f"Ranges.layouts: unknown layout {sorted(bad)[0]!r}")
        bad = set(self.robots) - {"burger", "waffle_pi"}
        if bad:
            raise ValueError(f"Ranges.robots: unknown model {sorted(bad)[0]!r}")
        if self.columns[0] < 1 or self.section_m[0] <= 0 or self.max_aspect < 1:
            raise ValueError("Ranges: need >= 1 column, sections > 0 m and max_aspect >= 1")
        if self.standoff_m[0] <= 0.2:
            raise ValueError(f"Ranges.standoff_m {self.standoff_m}: must be above 0.2 m")

    @staticmethod
    def lab() -> Ranges:
        """A 1/3-scale laboratory specimen: slender columns, low soffit, Waffle Pi at 0.4 m."""
        return Ranges(
            columns=(2, 6),
            layouts=("one_row", "two_rows"),
            section_m=(0.25, 0.4),
            max_aspect=1.5,
            round_p=0.25,
            extra_gap_m=(0.0, 1.5),
            skew_deg=(0.0, 20.0),
            soffit_m=(1.8, 2.2),
            beams_p=1.0,
            beam_depth_m=(0.15, 0.3),
            walls=(0, 1),
            wall_gap_m=(1.0, 2.0),
            clutter=(1, 4),
            clutter_gap_m=(1.0, 2.0),
            standoff_m=(0.4, 0.4),
            robots=("waffle_pi",),
            low_texture_p=0.0,
            camera_rate_hz=15.0,
        )


# ---------------------------------------------------------------------------------------------
# drawing


def _r3(v: float) -> float:
    return float(round(float(v), 3)) + 0.0  # + 0.0: no "-0.0" in the file


def _half_extents(w: float, d: float, yaw: float) -> tuple[float, float]:
    """Half extents along the deck's x and y of a w x d rectangle yawed by ``yaw``."""
    c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
    return w / 2 * c + d / 2 * s, w / 2 * s + d / 2 * c


class _Draw:
    """One draw of a world from ``Ranges`` (deck frame: x along the deck, y across, origin at
    the layout's first pier line); ``mapping()`` is the world file's mapping."""

    def __init__(
        self, rng: np.random.Generator, R: Ranges, shape_rng: np.random.Generator | None = None
    ) -> None:
        self.rng, self.R = rng, R
        self.shape_rng = shape_rng if shape_rng is not None else np.random.default_rng(0)
        self.model = str(rng.choice(list(R.robots)))
        self.radius = footprint_radius(self.model)
        lo, hi = R.standoff_m
        self.standoff = float(round(rng.uniform(lo, hi) / 0.05) * 0.05) if hi > lo else lo
        self.min_gap = 2 * self.radius + 2 * self.standoff
        self.skew = math.radians(rng.uniform(*R.skew_deg)) * float(rng.choice([-1.0, 1.0]))
        self.max_skew = math.radians(R.skew_deg[1])
        self.layout = str(rng.choice(list(R.layouts)))
        self.cols: list[tuple[float, float, float, float, float]] = []  # x, y, w, d, yaw
        self.bodies: list[np.ndarray] = []  # footprints of columns, walls, clutter
        self.clutter: list[dict[str, Any]] = []
        self.lines: list[tuple[float, float]] = []
        """Centres of the pier lines (beams run along them)."""

    def uniform(self, lo_hi: tuple[float, float]) -> float:
        return float(self.rng.uniform(*lo_hi))

    def gap(self) -> float:
        extra = (0.0, 0.3) if self.rng.random() < self.R.cramped_p else self.R.extra_gap_m
        return self.min_gap + self.uniform(extra)

    def section(self) -> tuple[float, float]:
        R = self.R
        w = self.uniform(R.section_m)
        if self.rng.random() < R.square_p:
            return round(w, 2), round(w, 2)
        d = self.uniform(
            (max(R.section_m[0], w / R.max_aspect), min(R.section_m[1], w * R.max_aspect))
        )
        return round(w, 2), round(d, 2)

    def place_columns(self) -> bool:
        n = int(self.rng.integers(self.R.columns[0], self.R.columns[1] + 1))
        if self.layout == "irregular":
            return self._irregular(n)
        per_line = 1 if self.layout == "one_row" or n == 1 else 2
        lines = -(-n // per_line)
        secs = [self.section() for _ in range(n)]
        # along a pier line (the columns' own y axis, skewed) the pair is ``across`` apart
        across = 0.0
        if per_line == 2:
            across = max(secs[2 * k][1] / 2 + secs[2 * k + 1][1] / 2 for k in range(n // 2))
            across += self.gap()
        axis = np.array([-math.sin(self.skew), math.cos(self.skew)])
        x, prev_hx = 0.0, 0.0
        for k in range(lines):
            members = secs[k * per_line : (k + 1) * per_line]
            hx = max(_half_extents(w, d, self.skew)[0] for w, d in members)
            if k:
                x += prev_hx + hx + self.gap()
            prev_hx = hx
            self.lines.append((x, 0.0))
            for m, (w, d) in enumerate(members):
                off = (m - (len(members) - 1) / 2) * across
                p = np.array([x, 0.0]) + axis * off
                self.cols.append((float(p[0]), float(p[1]), w, d, self.skew))
        return self._gaps_ok()

    def _irregular(self, n: int) -> bool:
        length, width = 2.5 * n + 2.0, float(self.rng.uniform(4.0, 9.0))
        for _ in range(n):
            w, d = self.section()
            for _try in range(300):
                jitter = math.radians(self.rng.uniform(-20.0, 20.0))
                yaw = float(np.clip(self.skew + jitter, -self.max_skew, self.max_skew))
                x, y = self.rng.uniform(0, length), self.rng.uniform(-width / 2, width / 2)
                poly = rect_corners(x, y, w, d, yaw)
                need = self.min_gap + self.uniform((0.0, 0.5))
                if all(polygon_gap(poly, q) >= need for q in self._col_polys()):
                    self.cols.append((float(x), float(y), w, d, yaw))
                    break
            else:
                return False
        return True

    def _col_polys(self) -> list[np.ndarray]:
        return [rect_corners(*c) for c in self.cols]

    def _gaps_ok(self) -> bool:
        polys = self._col_polys()
        return all(
            polygon_gap(polys[i], polys[j]) >= self.min_gap - 1e-6
            for i in range(len(polys))
            for j in range(i)
        )

    def deck_and_start(self) -> None:
        pts = np.vstack(self._col_polys())
        lo, hi = pts.min(0), pts.max(0)
        need = self.standoff + self.radius + 0.8
        mx = self.uniform((max(1.5, need), max(3.0, need)))
        my = self.uniform((max(1.2, need), max(3.0, need)))
        self.deck_c = (lo + hi) / 2
        self.deck_size = (hi - lo) + 2 * np.array([mx, my])
        self.soffit = round(self.uniform(self.R.soffit_m), 2)
        self.bodies = list(self._col_polys())
        sy = self.uniform((-0.3, 0.3)) * float(self.deck_size[1])
        self.start = np.array([lo[0] - self.uniform((1.0, 2.0)), self.deck_c[1] + sy])
        aim = np.mean(np.array(self.cols)[:, :2], axis=0) - self.start
        self.start_yaw = math.atan2(aim[1], aim[0]) + math.radians(self.uniform((-15.0, 15.0)))

    def _fits(self, poly: np.ndarray) -> bool:
        """A new body keeps 5 cm from every other and leaves the robot start its room."""
        keep = circle_polygon(
            float(self.start[0]), float(self.start[1]), self.radius + START_CLEARANCE_M
        )
        return polygon_gap(poly, keep) > 0.0 and all(
            polygon_gap(poly, b) >= 0.05 for b in self.bodies
        )

    def walls(self) -> None:
        R = self.R
        for _ in range(int(self.rng.integers(R.walls[0], R.walls[1] + 1))):
            x, y, w, d, yaw = self.cols[int(self.rng.integers(len(self.cols)))]
            face = int(self.rng.integers(4))
            n_loc = [(1, 0), (0, 1), (-1, 0), (0, -1)][face]
            c, s = math.cos(yaw), math.sin(yaw)
            normal = np.array([c * n_loc[0] - s * n_loc[1], s * n_loc[0] + c * n_loc[1]])
            tangent = np.array([-normal[1], normal[0]])
            thick, length = self.uniform((0.15, 0.3)), self.uniform((1.5, 6.0))
            half = (w if face % 2 == 0 else d) / 2
            p = (
                np.array([x, y])
                + normal * (half + self.uniform(R.wall_gap_m) + thick / 2)
                + tangent * self.uniform((-1.0, 1.0))
            )
            wyaw = math.atan2(tangent[1], tangent[0])
            poly = rect_corners(p[0], p[1], length, thick, wyaw)
            if self._fits(poly):
                self.bodies.append(poly)
                h = min(self.uniform((1.0, 3.0)), self.soffit - 0.05)
                self.clutter.append(
                    {
                        "type": "box",
                        "x": p[0],
                        "y": p[1],
                        "size": [length, thick, h],
                        "yaw": wyaw,
                        "label": "nonbridge",
                    }
                )

    def scatter(self) -> None:
        R = self.R
        for _ in range(int(self.rng.integers(R.clutter[0], R.clutter[1] + 1))):
            x, y, w, d, _yaw = self.cols[int(self.rng.integers(len(self.cols)))]
            a = self.rng.uniform(0, 2 * math.pi)
            direction = np.array([math.cos(a), math.sin(a)])
            gap = self.uniform(R.clutter_gap_m)
            if self.rng.random() < 0.6:
                sx, sy = self.uniform((0.3, 1.2)), self.uniform((0.3, 1.2))
                h = min(self.uniform((0.3, 1.6)), self.soffit - 0.05)
                yaw = math.radians(self.uniform((-45.0, 45.0)))
                p = np.array([x, y]) + direction * (
                    math.hypot(w, d) / 2 + gap + math.hypot(sx, sy) / 2
                )
                poly = rect_corners(p[0], p[1], sx, sy, yaw)
                item = {"type": "box", "size": [sx, sy, h], "yaw": yaw, "label": "nonbridge"}
            else:
                r = self.uniform((0.05, 0.3))
                h = min(self.uniform((0.5, 3.0)), self.soffit - 0.05)
                p = np.array([x, y]) + direction * (math.hypot(w, d) / 2 + gap + r)
                poly = circle_polygon(p[0], p[1], r)
                item = {"type": "cylinder", "radius": r, "height": h, "label": "nonstructural"}
            if self._fits(poly):
                self.bodies.append(poly)
                self.clutter.append({**item, "x": p[0], "y": p[1]})

    def mapping(self, name: str, seed: int) -> dict[str, Any]:
        """The world file's mapping, the deck frame turned by a drawn heading into the world's."""
        R, rng = self.R, self.rng
        heading = math.radians(rng.uniform(-180.0, 180.0))
        c, s = math.cos(heading), math.sin(heading)

        def world(p: Any) -> tuple[float, float]:
            x, y = float(p[0]), float(p[1])
            return _r3(c * x - s * y), _r3(s * x + c * y)

        def deg(yaw: float) -> float:
            return float(round((math.degrees(yaw + heading) + 180.0) % 360.0 - 180.0, 1))

        dx, dy = world(self.deck_c)
        deck = {
            "x": dx,
            "y": dy,
            "length": _r3(self.deck_size[0]),
            "width": _r3(self.deck_size[1]),
            "thickness": round(self.uniform((0.4, 1.0)), 2),
            "soffit": self.soffit,
            "yaw_deg": deg(0.0),
        }
        beams = []
        if rng.random() < R.beams_p:
            lines, skew = self.lines, self.skew
            if self.layout == "irregular":  # evenly spaced across the scatter, square to the deck
                xs = [c_[0] for c_ in self.cols]
                n = max(len(self.cols) // 2, 1)
                lines = [
                    (float(v), float(self.deck_c[1])) for v in np.linspace(min(xs), max(xs), n)
                ]
                skew = 0.0
            top = max(R.beam_depth_m[0], min(R.beam_depth_m[1], self.soffit - 1.0))
            depth = round(self.uniform((R.beam_depth_m[0], top)), 2)
            width = round(self.uniform((0.3, 0.8)), 2)
            for line in lines:
                bx, by = world(line)
                beams.append(
                    {
                        "x": bx,
                        "y": by,
                        "length": _r3(self.deck_size[1] / math.cos(skew)),
                        "width": width,
                        "depth": depth,
                        "yaw_deg": deg(math.pi / 2 + skew),
                    }
                )
        columns: list[dict[str, Any]] = []
        for i, (x, y, w, d, yaw) in enumerate(self.cols):
            cx, cy = world((x, y))
            if self.shape_rng.random() < R.round_p:  # inside the drawn rectangle, see above
                col = {"shape": "round", "diameter": min(w, d), "yaw_deg": deg(self.start_yaw)}
            else:
                col = {"width": w, "depth": d, "yaw_deg": deg(yaw)}
            columns.append({"id": f"C{i + 1}", "x": cx, "y": cy, **col})
        clutter = []
        for item in self.clutter:
            out = {"type": item["type"]}
            out["x"], out["y"] = world((item["x"], item["y"]))
            if item["type"] == "box":
                out["size"] = [_r3(v) for v in item["size"]]
                out["yaw_deg"] = deg(item["yaw"])
            else:
                out["radius"], out["height"] = _r3(item["radius"]), _r3(item["height"])
            out["label"] = item["label"]
            clutter.append(out)
        rx, ry = world(self.start)
        data: dict[str, Any] = {
            "name": name,
            "seed": int(seed),
            "bridge": {
                "deck": deck,
                "beams": beams,
                "columns": columns,
                "rails": bool(rng.random() < R.rails_p),
            },
            "clutter": clutter,
            "robot": {"model": self.model, "x": rx, "y": ry, "yaw_deg": deg(self.start_yaw)},
            "camera": {
                "width": 640,
                "height": 480,
                "hfov_deg": 60,
                "rate_hz": float(R.camera_rate_hz),
            },
            "low_texture": bool(rng.random() < R.low_texture_p),
        }
        return data


def ranges_for(
    lab: bool = False, robot: str | None = None, standoff_m: float | None = None, **ranges: Any
) -> Ranges:
    """The ``Ranges`` of a generator call: lab or default, with fields overridden by keyword
    (``columns=(2, 4)``), the robot and the stand-off fixed when given."""
    base = Ranges.lab() if lab else Ranges()
    names = {f.name for f in fields(Ranges)}
    unknown = sorted(set(ranges) - names)
    if unknown:
        raise ValueError(
            f"generate_world: unknown range {unknown[0]!r} (known: {', '.join(sorted(names))})"
        )
    overrides: dict[str, Any] = {
        k: tuple(v) if isinstance(v, list) else v for k, v in ranges.items()
    }
    R = replace(base, **overrides)
    if robot is not None:
        model = robot.lower().replace("-", "_")
        if model not in ("burger", "waffle_pi"):
            raise ValueError(f"--robot {robot!r}: expected burger or waffle_pi")
        R = replace(R, robots=(model,))
    if standoff_m is not None:
        radius = max(footprint_radius(m) for m in R.robots)
        if not (math.isfinite(standoff_m) and radius + 0.1 <= standoff_m <= 3.0):
            raise ValueError(f"--standoff {standoff_m}: must be between {radius + 0.1:.2f} and 3 m")
        R = replace(R, standoff_m=(float(standoff_m), float(standoff_m)))
    return R


def generate_world(
    seed: int,
    *,
    lab: bool = False,
    robot: str | None = None,
    standoff_m: float | None = None,
    max_draws: int = 60,
    **ranges: Any,
) -> dict[str, Any]:
    """The world-file mapping drawn for ``seed`` (deterministic), with its ``reachability:``
    labels; ``ranges`` override fields of ``Ranges`` (``Ranges.lab()`` with ``lab``)."""
    if int(seed) < 0:
        raise ValueError(f"--seed {seed}: must be >= 0")
    R = ranges_for(lab, robot, standoff_m, **ranges)
    rng = np.random.default_rng([int(seed), 29, _LAYOUT_STREAM])
    shape_rng = np.random.default_rng([int(seed), 29, _LAYOUT_STREAM, 2])
    name = f"{'lab' if lab else 'gen'}-{seed}"
    for _ in range(max_draws):
        draw = _Draw(rng, R, shape_rng)
        if not draw.place_columns():
            continue
        draw.deck_and_start()
        draw.walls()
        draw.scatter()
        data = draw.mapping(name, seed)
        try:
            world = parse_world(world_yaml(data), name)
        except WorldError:
            continue
        reach = face_reachability(world, draw.standoff)
        if not any(f.reachable for f in reach):
            continue
        data["reachability"] = {
            "robot": draw.model,
            "footprint_radius_m": draw.radius,
            "standoff_m": _r3(draw.standoff),
            "resolution_m": 0.05,
            "workspace_margin_m": WORKSPACE_MARGIN_M,
            "faces": len(reach),
            "reachable_faces": sum(f.reachable for f in reach),
            "per_face": [
                {
                    "column": f.column_id,
                    "face": f.face,
                    "reachable": f.reachable,
                    "why": f.why,
                    "clearance_m": _r3(f.clearance_m),
                    "path_m": None if f.path_m is None else _r3(f.path_m),
                }
                for f in reach
            ],
            "generator": {
                "version": GENERATOR_VERSION,
                "seed": int(seed),
                "lab": bool(lab),
                "layout": draw.layout,
            },
        }
        parse_world(world_yaml(data), name)  # what is written loads
        return data
    raise RuntimeError(f"seed {seed}: no valid world in {max_draws} draws (ranges too tight?)")


class _Flow(dict):
    """A mapping written on one line."""


class _Dumper(yaml.SafeDumper):
    pass


_Dumper.add_representer(
    _Flow, lambda d, m: d.represent_mapping("tag:yaml.org,2002:map", m, flow_style=True)
)


def _flow_leaves(x: Any, depth: int = 0) -> Any:
    """``x`` with every mapping below the top level that holds no list of mappings as a
    one-line mapping (a column, a clutter body, a face label per line)."""
    if isinstance(x, dict):
        inner = {k: _flow_leaves(v, depth + 1) for k, v in x.items()}
        nested = any(isinstance(v, list) and v and isinstance(v[0], dict) for v in x.values())
        nested |= any(isinstance(v, dict) and not isinstance(v, _Flow) for v in inner.values())
        return _Flow(inner) if depth >= 1 and not nested else inner
    if isinstance(x, list):
        return [_flow_leaves(v, depth + 1) for v in x]
    return x


def world_yaml(data: dict[str, Any], header: str | None = None) -> str:
    """World-file text of a generated mapping (block style, one line per body and label)."""
    text = yaml.dump(
        _flow_leaves(data), Dumper=_Dumper, sort_keys=False, default_flow_style=False, width=120
    )
    return (f"# {header}\n" if header else "") + text
