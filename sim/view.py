"""``sim view``: a top-down plan of a world next to one camera view from the robot's start."""

from __future__ import annotations

import math

import cv2
import numpy as np

from core.labels import LABEL_COLORS, Label
from robots.port import Pose2D
from sim.survey import auto_survey_path
from sim.world import (
    World,
    clutter_footprint,
    column_faces,
    column_footprint,
    deck_footprint,
    true_face_goals,
)


def render_plan(world: World, standoff_m: float = 1.5, px_per_m: float = 24.0) -> np.ndarray:
    """(H, W, 3) uint8 RGB plan: deck outline, columns with ids and face numbers, clutter,
    the robot start, the ground-truth face goals and the auto survey path."""
    polys = [deck_footprint(world.deck)] + [column_footprint(c) for c in world.columns]
    pts = np.vstack(polys + [[[world.robot.x, world.robot.y]]])
    lo, hi = pts.min(0) - 3.0, pts.max(0) + 3.0
    W, H = (np.ceil((hi - lo) * px_per_m)).astype(int)
    img = np.full((H, W, 3), 245, np.uint8)

    def px(p) -> np.ndarray:
        p = np.asarray(p, dtype=np.float64).reshape(-1, 2)
        return np.stack([(p[:, 0] - lo[0]) * px_per_m, (hi[1] - p[:, 1]) * px_per_m], -1).astype(
            np.int32
        )

    # 1 m grid
    for x in range(int(math.floor(lo[0])), int(math.ceil(hi[0])) + 1):
        cv2.line(img, tuple(px([x, lo[1]])[0]), tuple(px([x, hi[1]])[0]), (225, 225, 225), 1)
    for y in range(int(math.floor(lo[1])), int(math.ceil(hi[1])) + 1):
        cv2.line(img, tuple(px([lo[0], y])[0]), tuple(px([hi[0], y])[0]), (225, 225, 225), 1)
    deck = px(deck_footprint(world.deck))
    cv2.polylines(img, [deck], True, tuple(int(c) for c in LABEL_COLORS[Label.SLAB]), 2)
    for cl in world.clutter:
        colour = tuple(int(c) for c in LABEL_COLORS[cl.label])
        cv2.fillPoly(img, [px(clutter_footprint(cl))], colour)
    path = auto_survey_path(world, standoff_m)
    line = px([[world.robot.x, world.robot.y]] + [[w.x, w.y] for w in path])
    cv2.polylines(img, [line], False, (120, 120, 200), 1, cv2.LINE_AA)
    for col in world.columns:
        cv2.fillPoly(
            img, [px(column_footprint(col))], tuple(int(c) for c in LABEL_COLORS[Label.COLUMN])
        )
        for face, centre, n in column_faces(col):
            p = px(centre + n * 0.25)[0]
            cv2.putText(
                img, str(face), (p[0] - 4, p[1] + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 1
            )
        c = px([col.x, col.y])[0]
        cv2.putText(
            img,
            col.id,
            (c[0] - 10, c[1] - int(0.9 * px_per_m)),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.45,
            (20, 20, 20),
            1,
            cv2.LINE_AA,
        )
    for g in true_face_goals(world, standoff_m):
        p = px([g.x, g.y])[0]
        q = px([g.x + 0.4 * math.cos(g.yaw), g.y + 0.4 * math.sin(g.yaw)])[0]
        cv2.circle(img, tuple(p), 3, (0, 140, 0), -1)
        cv2.line(img, tuple(p), tuple(q), (0, 140, 0), 1)
    r = world.robot
    p = px([r.x, r.y])[0]
    q = px([r.x + 0.6 * math.cos(r.yaw_rad), r.y + 0.6 * math.sin(r.yaw_rad)])[0]
    cv2.circle(img, tuple(p), max(3, int(0.15 * px_per_m)), (30, 30, 30), -1)
    cv2.arrowedLine(img, tuple(p), tuple(q), (30, 30, 30), 2, tipLength=0.3)
    cv2.putText(
        img,
        f"{world.name}  (1 m grid)",
        (8, 18),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.5,
        (0, 0, 0),
        1,
        cv2.LINE_AA,
    )
    return img


def render_view(world: World, standoff_m: float = 1.5) -> np.ndarray:
    """Plan on top, the start camera view (RGB | labels) below, as one RGB image."""
    from core.labels import colorize
    from sim.robot import SimRobot

    robot = SimRobot(world)
    try:
        s = robot.start_pose_world
        rgb, _, labels = robot.render(Pose2D(s.x, s.y, s.yaw))
    finally:
        robot.close()
    cam = np.hstack([rgb, colorize(labels)])
    plan = render_plan(world, standoff_m)
    W = max(cam.shape[1], plan.shape[1])

    def pad(a: np.ndarray) -> np.ndarray:
        out = np.full((a.shape[0], W, 3), 255, np.uint8)
        out[:, : a.shape[1]] = a
        return out

    return np.vstack([pad(plan), pad(cam)])
