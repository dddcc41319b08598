"""Face goals: where the robot stands to photograph each face of a column (paper, eq. 2).

goal = face centre + outward normal x stand-off, yaw facing the face. A goal that falls inside an
obstacle or another column's footprint is pushed further out along the normal, in steps, up to
``max_push_m``; if it is still blocked it is returned flagged (``valid=False``) rather than
silently dropped, so the mission can decide. A goal from which another column stands between
the camera and the face is flagged too (``note="occluded"``): pushing a goal out of a column's
footprint along the normal can put it behind that column.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from mapping.boxes import Box


def face_tangent(normal_xy: Sequence[float] | np.ndarray) -> np.ndarray:
    """(2,) unit direction along a face: the outward normal turned +90 degrees, (-n_y, n_x).
    Lateral offsets along a face (image centring, goal shifts) are measured along it."""
    n = np.asarray(normal_xy, dtype=float)
    return np.array([-n[1], n[0]])


@dataclass(frozen=True, eq=False)
class FaceGoal:
    """Pose (map frame) from which face ``face`` of column ``column_id`` is photographed."""

    column_id: int
    face: int
    """0: +x 1: +y 2: -x 3: -y of the column's own axes."""
    x: float
    y: float
    yaw: float
    """Heading of the robot at the goal: towards the face (rad)."""
    face_center_xy: np.ndarray
    """(2,) centre of the face on the floor."""
    normal_xy: np.ndarray
    """(2,) outward unit normal of the face."""
    valid: bool = True
    """False when no free spot was found along the normal."""
    note: str = ""
    """Why the goal moved or is invalid (``pushed 0.15 m``, ``blocked``), empty otherwise."""

    @property
    def standoff_m(self) -> float:
        """Distance of the goal from the face."""
        return float(np.dot(np.array([self.x, self.y]) - self.face_center_xy, self.normal_xy))


def face_goals(
    column_id: int,
    box: Box,
    standoff_m: float,
    occupied: Callable[[np.ndarray], bool] | None = None,
    other_boxes: Sequence[Box] = (),
    clearance_m: float = 0.0,
    push_step_m: float = 0.05,
    max_push_m: float = 1.0,
) -> list[FaceGoal]:
    """The four goals of ``box``, faces 0..3.

    ``occupied(xy (2,)) -> bool`` says whether a map-frame point is blocked (e.g. an occupancy
    grid's ``not is_free``); ``other_boxes`` are the other columns, whose footprints grown by
    ``clearance_m`` (the robot radius) are blocked too.
    """
    if standoff_m <= 0.0:
        raise ValueError(f"standoff_m must be positive, got {standoff_m}")

    def blocked(xy: np.ndarray) -> bool:
        for other in other_boxes:
            if bool(other.contains_xy(xy, clearance_m)[0]):
                return True
        return bool(occupied(xy)) if occupied is not None else False

    goals = []
    for face in range(4):
        center = box.face_center(face)
        normal = box.face_normal(face)
        yaw = float(np.arctan2(-normal[1], -normal[0]))
        push = 0.0
        note = ""
        valid = True
        while blocked(center + normal * (standoff_m + push)):
            push += push_step_m
            if push > max_push_m + 1e-9:
                push, valid, note = 0.0, False, "blocked"
                break
        if valid and push > 0.0:
            note = f"pushed {push:.2f} m"
        xy = center + normal * (standoff_m + push)
        if valid and _occluded(center, xy, other_boxes, push_step_m):
            valid, note = False, "occluded"
        goals.append(
            FaceGoal(
                column_id=column_id,
                face=face,
                x=float(xy[0]),
                y=float(xy[1]),
                yaw=yaw,
                face_center_xy=center,
                normal_xy=normal,
                valid=valid,
                note=note,
            )
        )
    return goals


def _occluded(
    face_xy: np.ndarray, goal_xy: np.ndarray, others: Sequence[Box], step_m: float
) -> bool:
    """Whether another column's footprint lies on the line of sight from the goal to the face
    centre (sampled every ``step_m``, the face's own first step left out)."""
    if not others:
        return False
    length = float(np.linalg.norm(goal_xy - face_xy))
    n = max(int(np.ceil(length / max(step_m, 1e-3))), 1)
    s = np.linspace(0.0, 1.0, n + 1)[1:]
    pts = face_xy[None, :] + s[:, None] * (goal_xy - face_xy)[None, :]
    return any(bool(np.any(other.contains_xy(pts))) for other in others)
