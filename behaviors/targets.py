"""Target selection and mission conditions: SelectTarget (paper order or the fastest tour),
FaceDone, AllColumnsDone, SkipFace."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from behaviors.base import READ, WRITE, MissionBehaviour, Status, port
from behaviors.world_model import MissionQueries, Target
from navigation.errors import NavError
from navigation.limits import KinematicLimits
from navigation.tour import plan_tour

ORDERS = ("paper", "tour")


def tour_rates(navigator: Any) -> tuple[float, float]:
    """(m/s, rad/s) the navigator drives and turns in place at: its limits' top speed and the
    lower of its top yaw rate and its in-place turn cap (``NavParams.rotate_max_w``); the
    TurtleBot3 Burger's limits for a navigator that does not say."""
    lim = getattr(navigator, "limits", None)
    if not isinstance(lim, KinematicLimits):
        lim = KinematicLimits()
    w = lim.max_w
    params = getattr(navigator, "params", None)
    for cap in (getattr(params, "max_w_radps", None), getattr(params, "rotate_max_w", None)):
        if isinstance(cap, (int, float)) and cap > 0:
            w = min(w, float(cap))
    return float(lim.max_v), float(w)


def _tour_face(wm: MissionQueries, column_ids: list[int], standoff_m: float) -> Target | None:
    """The first face of the fastest tour (``navigation.tour``, the kinematic bound's solver)
    through the open faces of ``column_ids`` from the robot's pose, at the navigator's rates."""
    faces = [(cid, g) for cid in column_ids for g in wm.open_faces(cid, standoff_m)]
    if not faces:
        return None
    p = wm.perception.pose
    goals = np.array([[g.x, g.y, g.yaw] for _, g in faces], dtype=float)
    v, w = tour_rates(wm.services.navigator)
    first = plan_tour((p.x, p.y, p.yaw), goals, v, w).order[0]
    cid, g = faces[first]
    return Target(int(cid), int(g.face))


def _nearest_face(wm: MissionQueries, column_id: int, standoff_m: float) -> Target | None:
    faces = wm.open_faces(column_id, standoff_m)
    if not faces:
        return None
    p = wm.perception.pose
    best = min(faces, key=lambda g: math.hypot(g.x - p.x, g.y - p.y))
    return Target(int(column_id), int(best.face))


class SelectTarget(MissionBehaviour):
    """Choose the next face. ``order="paper"`` (Meng et al.): the nearest open face of the
    current column; when it has none, the unvisited column with the most points.
    ``order="tour"``: the first face of the fastest tour through every open face of every known
    column from where the robot stands (``navigation.tour``: the same solver and travel times
    as the kinematic bound, at the navigator's speed and turn rate), planned afresh each time
    as the map grows. FAILURE when no face is open (or ``max_columns`` columns were inspected)."""

    INPUT_PORTS = {
        "order": port(str, "paper", "paper | tour"),
        "standoff_m": port(float, -1.0, "stand-off distance; <= 0: the mission's"),
        "max_columns": port(int, 0, "inspect at most this many columns (0: all)", ge=0),
    }
    BELIEFS = {"perception": READ, "costmap": READ, "faces": WRITE, "log": WRITE}
    OUTPUT_PORTS = {"target": port(Target, None, "the chosen face")}

    def update(self) -> Status:
        wm = self.world
        order = self.inp("order")
        if order not in ORDERS:
            raise ValueError(f"SelectTarget '{self.name}': order must be one of {ORDERS}")
        s = float(self.inp("standoff_m"))
        s = s if s > 0 else wm.services.params.standoff_m
        if order == "tour":
            return self._by_tour(s)
        if wm.faces.current_column is not None:
            t = _nearest_face(wm, wm.faces.current_column, s)
            if t is not None:
                return self._choose(t)
        max_cols = int(self.inp("max_columns"))
        if max_cols > 0 and len(wm.faces.visited_columns) >= max_cols:
            self.feedback_message = f"{max_cols} column(s) inspected"
            return Status.FAILURE
        open_cols = [c for c in wm.columns() if wm.open_faces(int(c.id), s)]
        if not open_cols:
            self.feedback_message = "no open face"
            return Status.FAILURE
        unvisited = [c for c in open_cols if int(c.id) not in wm.faces.visited_columns]
        col = max(unvisited or open_cols, key=lambda c: int(c.n_points))
        t = _nearest_face(wm, int(col.id), s)
        if t is None:  # pragma: no cover - open_faces was non-empty a moment ago
            return Status.FAILURE
        return self._choose(t)

    def _by_tour(self, standoff_m: float) -> Status:
        wm = self.world
        ids = [int(c.id) for c in wm.columns()]
        max_cols = int(self.inp("max_columns"))
        if max_cols > 0 and len(wm.faces.visited_columns) >= max_cols:
            ids = [c for c in ids if c in wm.faces.visited_columns]  # finish those, no more
        t = _tour_face(wm, ids, standoff_m)
        if t is None:
            done = max_cols > 0 and len(wm.faces.visited_columns) >= max_cols
            self.feedback_message = f"{max_cols} column(s) inspected" if done else "no open face"
            return Status.FAILURE
        return self._choose(t)

    def _choose(self, t: Target) -> Status:
        """Make ``t`` the current target (a timeline line when its column is new)."""
        wm = self.world
        cid = int(t.column_id)
        if cid != wm.faces.current_column:
            wm.faces.current_column = cid
            col = wm.column(cid)
            n = int(col.n_points) if col is not None else 0
            wm.event("target", f"column {cid} ({n} points)")
        if cid not in wm.faces.visited_columns:
            wm.faces.visited_columns.append(cid)
        wm.faces.current_target = t
        self.out("target", t)
        return Status.SUCCESS


class FaceDone(MissionBehaviour):
    """SUCCESS when the face of ``target`` is done (or skipped)."""

    INPUT_PORTS = {"target": port(Target, None, "face to check")}
    BT_CATEGORY = "Condition"
    BELIEFS = {"faces": READ}
    OUTPUT_PORTS: dict = {}

    def update(self) -> Status:
        t: Target = self.inp("target")
        return Status.SUCCESS if self.world.face_finished(t.column_id, t.face) else Status.FAILURE


class AllColumnsDone(MissionBehaviour):
    """SUCCESS when at least ``min_columns`` columns are mapped and every face of every column
    is done or skipped (with ``max_columns`` > 0: once that many columns are finished)."""

    INPUT_PORTS = {
        "min_columns": port(int, 1, "columns that must be mapped", ge=1),
        "max_columns": port(int, 0, "stop after this many finished columns (0: all)", ge=0),
        "standoff_m": port(float, -1.0, "stand-off distance; <= 0: the mission's"),
    }
    BT_CATEGORY = "Condition"
    BELIEFS = {"costmap": READ, "faces": READ}
    OUTPUT_PORTS: dict = {}

    def update(self) -> Status:
        wm = self.world
        s = float(self.inp("standoff_m"))
        s = s if s > 0 else wm.services.params.standoff_m
        cols = wm.columns()
        finished = [int(c.id) for c in cols if not wm.open_faces(int(c.id), s)]
        max_cols = int(self.inp("max_columns"))
        if max_cols > 0:
            done = [c for c in wm.faces.visited_columns if c in finished]
            return Status.SUCCESS if len(done) >= max_cols else Status.FAILURE
        if len(cols) < int(self.inp("min_columns")):
            return Status.FAILURE
        return Status.SUCCESS if len(finished) == len(cols) else Status.FAILURE


class SkipFace(MissionBehaviour):
    """Give up on the face of ``target`` with its reason (recorded in the timeline and in the
    summary's ``faces_skipped_reasons``); SUCCESS. The reason is the face's last navigation
    failure (``faces.errors``, a ``NavError`` value); without one, ``capture_failed``
    when its images failed the quality checks, else ``unspecified``."""

    INPUT_PORTS = {"target": port(Target, None, "face to give up")}
    BELIEFS = {"faces": WRITE, "log": WRITE}
    OUTPUT_PORTS: dict = {}

    def update(self) -> Status:
        wm = self.world
        t: Target = self.inp("target")
        wm.skip_face(t, skip_reason(wm, t))
        return Status.SUCCESS


def skip_reason(wm: MissionQueries, target: Target) -> str:
    """Why the face of ``target`` is being given up (see ``SkipFace``)."""
    err = wm.faces.errors.get(target.key())
    if err is not None and err is not NavError.NONE:
        return err.value
    head = f"C{target.column_id} f{target.face}:"
    if any(
        e.kind == "capture" and e.text.startswith(head) and ("failed" in e.text or "no " in e.text)
        for e in wm.log.timeline
    ):
        return "capture_failed"
    return "unspecified"
