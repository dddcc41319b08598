"""Target selection and mission conditions: SelectTarget (paper order or shortest tour),
FaceDone, AllColumnsDone, SkipFace."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np

from behaviors.base import READ, WRITE, MissionBehaviour, Status, port
from behaviors.world_model import MissionQueries, Target
from navigation.errors import NavError

ORDERS = ("paper", "tour")


def tour_length(start_xy: Sequence[float], points_xy: np.ndarray, order: Sequence[int]) -> float:
    """Length of the open path start -> points[order[0]] -> points[order[1]] ... (metres)."""
    total, prev = 0.0, np.asarray(start_xy, dtype=float)
    for i in order:
        total += float(np.hypot(*(points_xy[i] - prev)))
        prev = points_xy[i]
    return total


def shortest_tour(start_xy: Sequence[float], points_xy: np.ndarray) -> list[int]:
    """Visiting order of ``points_xy`` (N, 2) from ``start_xy`` with the shortest open path:
    exact for N <= 7, nearest neighbour improved by 2-opt beyond."""
    pts = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    n = len(pts)
    if n <= 1:
        return list(range(n))
    if n <= 7:
        best = min(itertools.permutations(range(n)), key=lambda o: tour_length(start_xy, pts, o))
        return list(best)
    left, order, cur = set(range(n)), [], np.asarray(start_xy, dtype=float)
    while left:
        nxt = min(left, key=lambda i: float(np.hypot(*(pts[i] - cur))))
        order.append(nxt)
        left.remove(nxt)
        cur = pts[nxt]
    improved = True
    while improved:
        improved = False
        for i in range(n - 1):
            for j in range(i + 1, n):
                cand = order[:i] + order[i : j + 1][::-1] + order[j + 1 :]
                if tour_length(start_xy, pts, cand) < tour_length(start_xy, pts, order) - 1e-9:
                    order, improved = cand, True
    return order


def _nearest_face(wm: MissionQueries, column_id: int, standoff_m: float) -> Target | None:
    faces = wm.open_faces(column_id, standoff_m)
    if not faces:
        return None
    p = wm.perception.pose
    best = min(faces, key=lambda g: math.hypot(g.x - p.x, g.y - p.y))
    return Target(int(column_id), int(best.face))


class SelectTarget(MissionBehaviour):
    """Choose the next face: the nearest open face of the current column; when it has none,
    the column to inspect next — ``order="paper"``: the unvisited column with the most points
    (Meng et al.); ``order="tour"``: the first column of the shortest tour through the columns
    still open. FAILURE when no face is open (or ``max_columns`` columns were inspected)."""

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
        if wm.faces.current_column is not None:
            t = _nearest_face(wm, wm.faces.current_column, s)
            if t is not None:
                wm.faces.current_target = t
                self.out("target", t)
                return Status.SUCCESS
        max_cols = int(self.inp("max_columns"))
        if max_cols > 0 and len(wm.faces.visited_columns) >= max_cols:
            self.feedback_message = f"{max_cols} column(s) inspected"
            return Status.FAILURE
        open_cols = [c for c in wm.columns() if wm.open_faces(int(c.id), s)]
        if not open_cols:
            self.feedback_message = "no open face"
            return Status.FAILURE
        unvisited = [c for c in open_cols if int(c.id) not in wm.faces.visited_columns]
        pool = unvisited or open_cols
        if order == "paper":
            col = max(pool, key=lambda c: int(c.n_points))
        else:
            centres = np.array([np.asarray(c.box.center_xy, dtype=float) for c in pool])
            col = pool[shortest_tour((wm.perception.pose.x, wm.perception.pose.y), centres)[0]]
        cid = int(col.id)
        wm.faces.current_column = cid
        if cid not in wm.faces.visited_columns:
            wm.faces.visited_columns.append(cid)
        wm.event("target", f"column {cid} ({int(col.n_points)} points)")
        t = _nearest_face(wm, cid, s)
        if t is None:  # pragma: no cover - open_faces was non-empty a moment ago
            return Status.FAILURE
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
