"""ExploreForColumns: once every known column is done, drive on past the last one to look for
more (the paper stops there; a long viaduct shows its far columns only when the robot gets
closer), and look all around at the exploration goal before giving up (a column beside or behind
the path is not in view while the robot drives ahead).

Past the bridge's end the camera sees embankments, trees and buildings, and a segmenter that
takes some of them for columns would send the robot after them until the time limit. So a
column mapped once exploration has begun is a target only inside the *corridor* of the columns
already inspected (``Corridor``): along the viaduct's axis no farther than ``end_gap_m`` beyond
the farthest of them (nor before the first), across it no more than ``corridor_margin_m``
outside the band they span (mirrored about the axis: the other row counts). A column outside is
set aside with its faces skipped as ``outside_corridor`` (the timeline says how far out it
was), by ExploreForColumns while it explores and by DismissStrayColumns in front of the target
choice. Exploration ahead starts from the farthest *inspected* column, so a column set aside
never moves it on.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from py_trees.ports import NoDataAvailable

from behaviors.base import READ, WRITE, MissionBehaviour, Status, port
from behaviors.world_model import MissionQueries, Target
from navigation.errors import NavState

OUTSIDE_CORRIDOR = "outside_corridor"
"""The skip reason of the faces of a column set aside by the corridor rule."""


@dataclass
class Corridor:
    """Where the bridge's columns can be, from those already inspected (see the module
    docstring): the viaduct's axis through the map origin (the start) at ``direction_rad``,
    ``end_gap_m`` along it past the farthest (and before the first) reference column,
    ``margin_m`` across it outside the reference columns' band. Inactive (nothing is judged)
    until ``begin`` (the first exploration); from then on, ``accepted`` columns (known at
    ``begin``, or judged inside since) and ``dismissed`` ones are not judged again."""

    end_gap_m: float = 8.0
    """0: no limit along the axis."""
    margin_m: float = 4.0
    """0: no limit across the axis."""
    direction_rad: float = 0.0
    active: bool = False
    accepted: set[int] = field(default_factory=set)
    dismissed: set[int] = field(default_factory=set)

    def begin(self, direction_rad: float, column_ids: Iterable[int]) -> None:
        """Exploration begins: the columns mapped so far are the bridge's (once; later calls
        change nothing)."""
        if self.active:
            return
        self.direction_rad = float(direction_rad)
        self.accepted.update(int(i) for i in column_ids)
        self.active = True

    def frame(self) -> tuple[np.ndarray, np.ndarray]:
        """(axis, normal): unit vectors along and across the viaduct (map frame)."""
        axis = np.array([math.cos(self.direction_rad), math.sin(self.direction_rad)])
        return axis, np.array([-axis[1], axis[0]])

    def reference(self, wm: MissionQueries) -> list[Any]:
        """The accepted columns with a face done (inspected), else every accepted one."""
        cols = [c for c in wm.columns() if int(c.id) in self.accepted]
        done = [c for c in cols if _inspected(wm, c)]
        return done or cols

    def outside(self, xy: np.ndarray, ref: list[Any]) -> str | None:
        """Why a column centred at ``xy`` is outside the corridor of ``ref``, else None."""
        if not ref:
            return None
        axis, normal = self.frame()
        centres = np.array([np.asarray(c.box.center_xy, dtype=float) for c in ref])
        along, across = centres @ axis, np.abs(centres @ normal)
        a, x = float(xy @ axis), abs(float(xy @ normal))
        if self.end_gap_m > 0 and a > along.max() + self.end_gap_m:
            return f"{a - along.max():.1f} m past the farthest inspected column"
        if self.end_gap_m > 0 and a < along.min() - self.end_gap_m:
            return f"{along.min() - a:.1f} m before the first inspected column"
        if self.margin_m > 0 and x > across.max() + self.margin_m:
            return f"{x - across.max():.1f} m beside the rows"
        return None

    def judge(self, wm: MissionQueries) -> tuple[list[int], list[int]]:
        """Judge the columns mapped since the last call: (accepted, dismissed) ids (none while
        inactive). A dismissed column's faces are skipped as ``outside_corridor``, with a
        timeline line."""
        if not self.active:
            return [], []
        new = [
            c
            for c in wm.columns()
            if int(c.id) not in self.accepted and int(c.id) not in self.dismissed
        ]
        if not new:
            return [], []
        ref = self.reference(wm)
        ok: list[int] = []
        out: list[int] = []
        for c in new:
            cid = int(c.id)
            xy = np.asarray(c.box.center_xy, dtype=float)
            why = self.outside(xy, ref)
            if why is None:
                self.accepted.add(cid)
                ok.append(cid)
                continue
            self.dismissed.add(cid)
            out.append(cid)
            wm.event(
                "explore",
                f"column {cid} at ({xy[0]:.1f}, {xy[1]:.1f}) is outside the corridor ({why}):"
                " not a target",
            )
            for f in range(4):
                wm.skip_face(Target(cid, f), OUTSIDE_CORRIDOR)
        return ok, out


def _inspected(wm: MissionQueries, col: Any) -> bool:
    """True when a face of ``col`` has been imaged."""
    cid = int(col.id)
    return bool(set(getattr(col, "faces_done", ()))) or any(
        (cid, f) in wm.faces.done for f in range(4)
    )


class ExploreForColumns(MissionBehaviour):
    """Look for columns the map does not have yet, at a list of viewpoints tried in turn:

    1. across the viaduct (``look_across``): a viaduct's piers are symmetric about its axis (the
       line through the start along ``direction_deg``), so a known column with no partner at its
       mirror image across the axis points at one the map missed; the viewpoint is on the
       mirror's side, ``view_m`` from that image (on the axis when closer);
    2. along the viaduct: ``step_m`` beyond the farthest inspected column, in the middle of the
       rows.

    At each viewpoint the robot turns on the spot through ``sweep_deg``. SUCCESS as soon as a new
    column is mapped inside the corridor (``corridor``, DismissStrayColumns' output: see the
    module docstring; one outside is set aside and exploring goes on); FAILURE when every
    viewpoint is done (or unreachable) without one, or the along-viaduct goal lies farther than
    ``max_range_m`` from the start. A viewpoint explored once is not tried again by this node.
    The first exploration begins the corridor: every column mapped before it is the bridge's."""

    INPUT_PORTS = {
        "step_m": port(float, 4.0, "how far beyond the last column to look", gt=0.0),
        "direction_deg": port(float, 0.0, "direction of the viaduct in the map frame"),
        "max_range_m": port(float, 60.0, "never explore farther than this from the start", gt=0.0),
        "xy_tol_m": port(float, 0.4, "how close to the exploration goal is close enough", gt=0.0),
        "sweep_deg": port(float, 360.0, "turn this far on the spot at the goal (0: none)", ge=0.0),
        "sweep_radps": port(
            float, 0.5, "turn rate of the sweep (slow enough to keep tracking)", gt=0.0
        ),
        "look_across": port(bool, True, "first look at the mirror image of unpaired columns"),
        "view_m": port(float, 2.5, "distance from a mirror image to look at it from", gt=0.0),
        "corridor": port(
            Corridor, None, "from DismissStrayColumns (unset: one of this node's own, 8 m / 4 m)"
        ),
    }
    BELIEFS = {"perception": READ, "costmap": WRITE, "faces": WRITE, "log": WRITE}
    OUTPUT_PORTS: dict = {}

    PAIR_RADIUS_M = 1.5
    """A known column this close to a mirror image is that column's partner."""
    MIN_ACROSS_M = 1.0
    """Columns closer to the axis than this have no mirror image to look for."""
    SAME_VIEW_M = 1.0
    """Viewpoints closer than this to one explored before are not explored again."""

    def initialise(self) -> None:
        wm = self.world
        if not hasattr(self, "_explored"):
            self._explored: list[tuple[float, float]] = []
        a = math.radians(self.inp("direction_deg"))
        try:
            shared = self.inp("corridor")
        except NoDataAvailable:
            shared = None
        if isinstance(shared, Corridor):
            self._corridor = shared
        elif not hasattr(self, "_corridor"):
            self._corridor = Corridor()
        corridor = self._corridor
        corridor.begin(a, (int(c.id) for c in wm.columns()))
        corridor.judge(wm)  # mapped since the last exploration and not judged yet
        self._known = set(corridor.accepted)
        """The columns accepted before this exploration: one accepted since is a new column
        (whichever node judged it)."""
        cols = corridor.reference(wm)
        self._axis = np.array([math.cos(a), math.sin(a)])
        self._yaw = a
        self._out_of_range = False
        self._todo = self._viewpoints(cols)
        self._give_up = not self._todo
        self._reason = "no new column"
        if self._give_up:
            self._reason = (
                "exploration range reached" if self._out_of_range else "every viewpoint explored"
            )
        else:
            self._start_next()

    def _viewpoints(self, cols: list) -> list[tuple[float, float, str]]:
        """(x, y, why) of the viewpoints to try, in order, none explored before; ``cols`` are
        the corridor's reference columns."""
        wm = self.world
        axis = self._axis
        normal = np.array([-axis[1], axis[0]])
        found: list[tuple[float, float, str]] = []
        if cols:
            centres = np.array([np.asarray(c.box.center_xy, dtype=float) for c in cols])
            along, across = centres @ axis, centres @ normal
            far, mid = float(along.max()), float(across.mean())
        else:
            far = float(np.array([wm.perception.pose.x, wm.perception.pose.y]) @ axis)
            along = across = np.zeros(0)
            mid = 0.0
        if self.inp("look_across"):
            here = np.array([wm.perception.pose.x, wm.perception.pose.y])
            sites = []
            for al, ac in zip(along, across, strict=True):
                if abs(ac) < self.MIN_ACROSS_M:
                    continue
                image = al * axis - ac * normal
                if np.min(np.hypot(*(centres - image).T)) < self.PAIR_RADIUS_M:
                    continue  # partnered
                side = -math.copysign(max(0.0, abs(ac) - self.inp("view_m")), ac)
                view = al * axis + side * normal
                sites.append((float(np.hypot(*(view - here))), view))
            for _, v in sorted(sites, key=lambda t: t[0]):
                found.append((float(v[0]), float(v[1]), "across"))
        d = far + self.inp("step_m")
        if math.hypot(d, mid) <= self.inp("max_range_m"):
            ahead = d * axis + mid * normal
            found.append((float(ahead[0]), float(ahead[1]), "ahead"))
        else:
            self._out_of_range = True
        todo: list[tuple[float, float, str]] = []
        for x, y, why in found:
            seen = self._explored + [(t[0], t[1]) for t in todo]
            if all(math.hypot(x - ex, y - ey) >= self.SAME_VIEW_M for ex, ey in seen):
                todo.append((x, y, why))
        return todo

    def _start_next(self) -> None:
        wm = self.world
        x, y, why = self._todo.pop(0)
        self._explored.append((x, y))
        self._goal = (x, y, self._yaw)
        self._sweep_left: float | None = None
        """Radians still to turn at the goal; None while driving there."""
        self._last_yaw = 0.0
        wm.services.navigator.set_goal(self._goal, self.inp("xy_tol_m"), math.pi)
        # the grid's bounds hold the navigator's goal: rebuild it now, or a goal beyond the
        # known columns lies off the current grid and reads as blocked
        wm.rebuild_grid()
        where = "across the viaduct" if why == "across" else "further along"
        wm.event("explore", f"looking for more columns {where} at ({x:.1f}, {y:.1f})")

    def _next_or_fail(self) -> Status:
        """The next viewpoint, or FAILURE with ``self._reason`` when none is left."""
        self.world.services.robot.stop()
        if self._todo:
            self._start_next()
            return Status.RUNNING
        self.feedback_message = self._reason
        return Status.FAILURE

    def update(self) -> Status:
        wm = self.world
        if self._give_up:
            self.feedback_message = self._reason
            return Status.FAILURE
        self._corridor.judge(wm)
        ids = {int(c.id) for c in wm.columns()}
        if (self._corridor.accepted - self._known) & ids:
            wm.services.robot.stop()
            wm.event("explore", "new column found")
            return Status.SUCCESS
        p = wm.perception.pose
        if self._sweep_left is not None:
            turned = abs(math.remainder(p.yaw - self._last_yaw, 2 * math.pi))
            self._sweep_left -= turned
            self._last_yaw = p.yaw
            if self._sweep_left <= 0:
                self._reason = "no new column"
                return self._next_or_fail()
            wm.services.robot.drive(0.0, self.inp("sweep_radps"))
            return Status.RUNNING
        if wm.costmap.grid is None:
            wm.services.robot.stop()
            return Status.RUNNING
        status = wm.services.navigator.update(
            wm.now(), (p.x, p.y, p.yaw), wm.perception.velocity(), wm.costmap.grid
        )
        state = NavState(status.state)
        if state is NavState.SUCCEEDED and self.inp("sweep_deg") > 0:
            wm.event("explore", "looking around")
            self._sweep_left = math.radians(self.inp("sweep_deg"))
            self._last_yaw = p.yaw
            wm.services.robot.drive(0.0, self.inp("sweep_radps"))
            return Status.RUNNING
        if state is NavState.SUCCEEDED:
            self._reason = "no new column"
            return self._next_or_fail()
        if state is NavState.FAILED:
            wm.event("explore", f"exploration goal not reached ({status.reason})")
            self._reason = f"explore: {status.reason}"
            return self._next_or_fail()
        wm.services.robot.drive(float(status.v), float(status.w))
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        self.stop_robot()
        if new_status == Status.INVALID:
            try:
                self.world.services.navigator.cancel()
            except RuntimeError:
                pass


class DismissStrayColumns(MissionBehaviour):
    """Keep the corridor (``Corridor``, see the module docstring) and set aside the columns
    mapped outside it before they become targets: their faces are skipped as
    ``outside_corridor``. The corridor goes to ``corridor`` for ExploreForColumns, whose first
    exploration begins it: until then every column counts. Always SUCCESS."""

    INPUT_PORTS = {
        "end_gap_m": port(
            float,
            8.0,
            "corridor: this far along past the farthest inspected column (m; 0: no end)",
            ge=0.0,
        ),
        "corridor_margin_m": port(
            float,
            4.0,
            "corridor: this far across outside the inspected rows (m; 0: no limit)",
            ge=0.0,
        ),
    }
    BELIEFS = {"faces": WRITE, "log": WRITE}
    OUTPUT_PORTS = {"corridor": port(Corridor, None, "where the bridge's columns can be")}

    def update(self) -> Status:
        if not hasattr(self, "_corridor"):
            self._corridor = Corridor(self.inp("end_gap_m"), self.inp("corridor_margin_m"))
        self.out("corridor", self._corridor)
        self._corridor.judge(self.world)
        return Status.SUCCESS
