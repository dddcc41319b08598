"""Face goals (paper eq. 2): hand-computed poses, pushing out of obstacles, flags."""

import numpy as np
import pytest

from mapping.boxes import Box
from mapping.goals import face_goals


def _box(x=0.0, y=0.0, w=1.0, d=0.6, yaw=0.0):
    return Box(np.array([x, y]), np.array([w, d]), yaw, 0.0, 3.0)


def test_goals_of_an_axis_aligned_box():
    goals = face_goals(3, _box(), standoff_m=1.0)
    assert [g.face for g in goals] == [0, 1, 2, 3]
    xy = np.array([[g.x, g.y] for g in goals])
    np.testing.assert_allclose(xy, [[1.5, 0.0], [0.0, 1.3], [-1.5, 0.0], [0.0, -1.3]], atol=1e-12)
    yaws = [g.yaw for g in goals]
    np.testing.assert_allclose(np.cos(yaws), [-1, 0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(np.sin(yaws), [0, -1, 0, 1], atol=1e-12)
    assert all(g.valid and g.note == "" and g.column_id == 3 for g in goals)
    assert goals[1].standoff_m == pytest.approx(1.0)


def test_goals_of_a_rotated_box():
    goals = face_goals(1, _box(x=2.0, y=1.0, yaw=np.pi / 2), standoff_m=0.5)
    # Face 0 (+x of the box) points along map +y; the face is 0.5 m from the centre.
    assert (goals[0].x, goals[0].y) == pytest.approx((2.0, 2.0))
    assert goals[0].yaw == pytest.approx(-np.pi / 2)
    np.testing.assert_allclose(goals[0].face_center_xy, [2.0, 1.5], atol=1e-12)


def test_goal_inside_another_column_is_pushed_out_along_the_normal():
    # footprint x in [1.12, 2.12], y in [0.05, 0.65]; grown by 0.1 m it covers the nominal goal
    # (1.5, 0) and is blocked up to x = 2.22, but the line of sight y = 0 passes beside it
    other = _box(x=1.62, y=0.35)
    goals = face_goals(1, _box(), standoff_m=1.0, other_boxes=[other], clearance_m=0.1)
    g = goals[0]
    # Nominal x = 1.5; the first 5 cm step past 2.22 is x = 2.25 (push 0.75 m).
    assert g.valid and g.x == pytest.approx(2.25) and g.note == "pushed 0.75 m"
    assert all(h.valid and h.note == "" for h in goals[1:])


def test_goal_pushed_behind_another_column_is_flagged_occluded():
    # the other column stands square in front of face 0: pushed out past it, the robot would
    # photograph that column's back from 0.13 m (viaduct_6: a drift copy's face goal)
    other = _box(x=1.62)
    goals = face_goals(1, _box(), standoff_m=1.0, other_boxes=[other], clearance_m=0.1)
    assert not goals[0].valid and goals[0].note == "occluded"
    assert all(h.valid for h in goals[1:])


def test_goal_in_an_occupied_area_is_flagged_when_no_free_spot():
    def occupied(xy):
        return xy[1] > 0.5  # everything north of the column is blocked

    goals = face_goals(1, _box(), standoff_m=0.8, occupied=occupied, max_push_m=0.5)
    assert not goals[1].valid and goals[1].note == "blocked"
    assert goals[1].y == pytest.approx(0.3 + 0.8)  # the nominal goal, flagged
    assert goals[3].valid


def test_bad_standoff():
    with pytest.raises(ValueError, match="standoff"):
        face_goals(1, _box(), standoff_m=0.0)
