"""navigation.testing: the unicycle model's acceleration limits, collisions and faults."""

import math

import numpy as np

from navigation.limits import KinematicLimits
from navigation.testing import BoxObstacle, UnicycleSim

LIM = KinematicLimits()


def test_acceleration_limited_straight_drive():
    sim = UnicycleSim(LIM, np.zeros(3))
    sim.step(0.22, 0.0, 0.1)  # 2.5 m/s^2 reaches 0.22 m/s after 0.088 s
    assert sim.v == 0.22
    # over 5 sub-steps of 0.02 s: speeds 0.05, 0.1, 0.15, 0.2, 0.22 -> 0.0144 m
    assert math.isclose(sim.pose[0], 0.0144, abs_tol=1e-12)
    sim.step(0.0, 2.84, 0.1)  # braking to 0 while the yaw rate ramps at 3.2 rad/s^2
    assert math.isclose(sim.w, 0.32, abs_tol=1e-12) and sim.v == 0.0


def test_box_distance_is_signed():
    box = BoxObstacle((1.0, 0.0), (0.4, 0.2), yaw_rad=0.0)
    d = box.distance(np.array([[1.0, 0.0], [1.5, 0.0], [1.5, 0.4]]))
    np.testing.assert_allclose(d, [-0.1, 0.3, math.hypot(0.3, 0.3)])


def test_a_move_into_an_obstacle_is_refused_and_counted():
    sim = UnicycleSim(LIM, np.array([0.0, 0.0, 0.0]), [BoxObstacle((0.2, 0.0), (0.1, 1.0))])
    for _ in range(20):
        sim.step(0.22, 0.0, 0.1)
    assert sim.pose[0] < 0.05 + 1e-9  # the disc's edge stops at the box face (x = 0.15)
    assert sim.collisions >= 1


def test_stall_and_appearing_obstacle():
    sim = UnicycleSim(
        LIM,
        np.zeros(3),
        [BoxObstacle((5.0, 0.0), (1.0, 1.0), appears_at_s=1.5)],
        stalls=[(0, 0.95)],
    )
    for _ in range(10):
        sim.step(0.2, 0.0, 0.1)
    assert np.allclose(sim.pose, 0.0) and sim.velocity() == (0.0, 0.0)
    assert sim.active() == []
    sim.step(0.2, 0.0, 1.0)
    assert sim.pose[0] > 0.0 and len(sim.active()) == 1


def test_the_bent_dead_end_fits_a_waffle_pi_that_cannot_turn_in_it():
    from navigation.footprint import Footprint, can_turn_around, footprint_collides
    from navigation.testing import bent_dead_end

    fp = Footprint.waffle_pi()
    d = bent_dead_end(25.0)
    line = d.centre_line(0.05, 1.0)
    assert len(line) == 44 + 20 and np.allclose(line[0], (-1.0, 0.0))
    assert np.allclose(line[-1], d.point(0.95))
    drive_in = d.centre_line(0.02, 0.76)  # to 0.74 m into the bent leg
    heading = np.arctan2(*np.diff(drive_in, axis=0)[:, ::-1].T)
    poses = np.column_stack([drive_in[1:], heading])
    inside = drive_in[1:, 0] > 0.3
    assert not footprint_collides(d.grid, poses[inside], fp).any()  # it fits all the way in
    assert not can_turn_around(d.grid, d.point(0.75), fp)  # but cannot turn at the end
    assert can_turn_around(d.grid, np.array([-0.5, 0.0]), fp)  # out on the open floor
