"""Auto survey path: every face goal visited facing the face, every leg collision-free."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robots.port import Pose2D
from sim.survey import PathFollower, Waypoint, _poly_distance, auto_survey_path, load_path_file
from sim.world import column_footprint, load_world, true_face_goals


@pytest.mark.parametrize("name", ["viaduct_6", "skewed_6", "cluttered_6"])
def test_auto_path_visits_faces_without_hitting_columns(name: str) -> None:
    world = load_world(name)
    path = auto_survey_path(world, 1.5)
    turns = [w for w in path if w.yaw is not None]
    goals = true_face_goals(world, 1.5)
    visited = {
        (g.column_index, g.face)
        for g in goals
        for w in turns
        if math.hypot(w.x - g.x, w.y - g.y) < 1e-9
    }
    # every column is passed; in clear worlds every face goal is visited
    assert {c for c, _ in visited} == set(range(len(world.columns)))
    if name != "cluttered_6":
        assert len(visited) == len(goals)
    pts = np.array([[world.robot.x, world.robot.y]] + [[w.x, w.y] for w in path])
    dense = np.vstack([np.linspace(a, b, 40) for a, b in zip(pts[:-1], pts[1:])])
    for col in world.columns:
        d = _poly_distance(dense, column_footprint(col))
        assert d.min() > 0.25  # robot radius 0.1 + clearance
    # the faces are photographed from 1-3 m
    for w in turns:
        dmin = min(
            _poly_distance(np.array([[w.x, w.y]]), column_footprint(c))[0] for c in world.columns
        )
        assert 1.0 <= dmin <= 3.0


def test_follower_reaches_and_turns() -> None:
    f = PathFollower([Waypoint(1.0, 0.0, math.pi / 2)])
    v, w = f.command(Pose2D(0.0, 0.0, 0.0))
    assert v > 0 and abs(w) < 1e-9
    v, w = f.command(Pose2D(1.0, 0.0, 0.0))
    assert v == 0 and w > 0
    assert f.command(Pose2D(1.0, 0.0, math.pi / 2)) == (0.0, 0.0) and f.done


def test_path_file_formats(tmp_path) -> None:
    txt = tmp_path / "p.txt"
    txt.write_text("# x y yaw\n0 0\n1.5 2 90\n")
    wps = load_path_file(txt)
    assert wps == [Waypoint(0.0, 0.0), Waypoint(1.5, 2.0, math.pi / 2)]
    yml = tmp_path / "p.yaml"
    yml.write_text("- [0, 1]\n- [2, 3, 180]\n")
    assert load_path_file(yml)[1] == Waypoint(2.0, 3.0, math.pi)
    bad = tmp_path / "b.txt"
    bad.write_text("0 0\n1 two\n")
    with pytest.raises(ValueError, match=r"b.txt:2: expected numbers"):
        load_path_file(bad)
