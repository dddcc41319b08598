"""navigation.recovery: spin, back-up and wait, bounded in time and collision-checked."""

import math

import numpy as np
import pytest

from mapping.grid import GridParams, build_grid
from navigation.errors import NavState
from navigation.limits import KinematicLimits
from navigation.recovery import BackOut, BackUp, Spin, Wait, rotate_command
from navigation.testing import BoxObstacle, UnicycleSim, bent_dead_end, run_recovery

LIM = KinematicLimits()
OPEN = build_grid(None, [], GridParams(assume_free=True), 0.1, (-3, -3, 3, 3))


def test_spin_turns_by_the_angle_and_stops():
    sim = UnicycleSim(LIM, np.array([0.0, 0.0, 3.0]))
    spin = Spin(math.pi / 2, LIM)
    assert run_recovery(sim, spin, OPEN) is NavState.SUCCEEDED
    turned = sim.pose[2] - 3.0
    assert abs(turned - math.pi / 2) < 0.06  # 0.03 rad tolerance + the last step's coasting
    assert sim.t <= spin.time_allowance_s


def test_spin_times_out_when_the_robot_cannot_turn():
    sim = UnicycleSim(LIM, np.zeros(3), stalls=[(0.0, 100.0)])
    spin = Spin(math.pi, LIM, time_allowance_s=3.0)
    assert run_recovery(sim, spin, OPEN) is NavState.FAILED and spin.reason == "timeout"
    assert 3.0 <= sim.t <= 3.2


def test_backup_drives_the_distance_backwards():
    sim = UnicycleSim(LIM, np.array([0.0, 0.0, 0.0]))
    assert run_recovery(sim, BackUp(0.15, 0.05, LIM), OPEN) is NavState.SUCCEEDED
    assert -0.17 <= sim.pose[0] <= -0.15 and abs(sim.pose[1]) < 1e-9
    # 0.15 m at 0.05 m/s: 3 s plus the ramp
    assert 3.0 <= sim.t <= 3.5


def test_backup_refuses_to_reverse_into_an_obstacle():
    wall = BoxObstacle((-0.3, 0.0), (0.1, 1.0))  # 0.15 m behind the robot's back edge
    grid = build_grid(None, [wall.as_box()], GridParams(assume_free=True), 0.1, (-2, -2, 2, 2))
    sim = UnicycleSim(LIM, np.zeros(3), [wall])
    b = BackUp(0.3, 0.05, LIM)
    assert run_recovery(sim, b, grid) is NavState.FAILED and b.reason == "collision_ahead"
    assert sim.collisions == 0


def test_wait_stands_still_for_its_duration():
    sim = UnicycleSim(LIM, np.zeros(3))
    assert run_recovery(sim, Wait(2.0, LIM), OPEN) is NavState.SUCCEEDED
    assert abs(sim.t - 2.0) < 1e-9 and np.allclose(sim.pose, 0.0)


def test_rotate_command_respects_acceleration_and_braking():
    w = rotate_command(3.0, 0.0, LIM, 0.1)
    assert abs(w - 0.32) < 1e-9  # 3.2 rad/s^2 over 0.1 s
    # braking: at 0.05 rad from the target the command is small (proportional term 2/s)
    assert abs(rotate_command(0.05, 0.1, LIM, 0.1) - 0.1) < 1e-9
    assert rotate_command(-1.0, 0.0, LIM, 0.1) < 0


# --- BackOut: a Waffle Pi in dead ends too narrow to turn in (corridor 0.48 m wide: it fits,
# 0.31 m, but a turn in place sweeps a 0.51 m circle)
def _dead_end(bend_deg: float):
    """``navigation.testing.bent_dead_end``: the grid, the centre line in (the trail, 5 cm
    apart, 0.95 m into the bent leg), the point 0.75 m into the bent leg and its heading."""
    d = bent_dead_end(bend_deg)
    return d.grid, d.centre_line(0.05, 1.0), d.point(0.75), d.bend_rad


def _run_logged(sim, rec, grid, dt=0.1):
    rec.start(sim.t, tuple(sim.pose))
    poses = [sim.pose.copy()]
    state = NavState.RUNNING
    for _ in range(2000):
        v, w, state = rec.step(sim.t, tuple(sim.pose), grid)
        if state is not NavState.RUNNING:
            break
        sim.step(v, w, dt)
        poses.append(sim.pose.copy())
    return state, np.array(poses)


def test_backout_leaves_a_bent_dead_end_where_backing_straight_hits_its_side():
    from navigation.footprint import Footprint, can_turn_around, footprint_collides

    fp = Footprint.waffle_pi()
    lim = KinematicLimits(max_v=0.26, max_w=1.82, radius_m=0.15)
    grid, trail, end, yaw = _dead_end(25.0)
    start = np.array([*end, yaw])
    assert not footprint_collides(grid, start, fp)[0] and not can_turn_around(grid, end, fp)
    sim = UnicycleSim(lim, start.copy())
    rec = BackOut(trail, fp, max_distance_m=3.0, limits=lim)
    state, poses = _run_logged(sim, rec, grid)
    assert state is NavState.SUCCEEDED, rec.reason
    assert not footprint_collides(grid, poses, fp).any()  # the polygon never touched a wall
    assert poses[-1][0] < 0.0 and can_turn_around(grid, poses[-1][:2], fp)  # out on the floor
    # Nav2's BackUp, straight back along the bent corridor, is stopped by its side
    sim = UnicycleSim(lim, start.copy())
    straight = BackUp(2.5, 0.08, lim)
    state, poses = _run_logged(sim, straight, grid)
    assert footprint_collides(grid, poses, fp).any() or state is NavState.FAILED


def test_backout_gives_up_without_room_to_turn_within_its_distance():
    from navigation.footprint import Footprint

    fp = Footprint.waffle_pi()
    lim = KinematicLimits(max_v=0.26, max_w=1.82, radius_m=0.15)
    grid, trail, end, yaw = _dead_end(0.0)
    sim = UnicycleSim(lim, np.array([*end, yaw]))
    rec = BackOut(trail, fp, max_distance_m=0.5, limits=lim)
    state, poses = _run_logged(sim, rec, grid)
    assert state is NavState.FAILED and rec.reason == "no_room_to_turn"
    assert 0.5 <= float(np.hypot(*(poses[-1][:2] - end))) <= 0.6
    with pytest.raises(ValueError, match="BackOut.max_distance_m must be > 0"):
        BackOut(trail, fp, max_distance_m=0.0)


def test_spin_with_the_footprint_refuses_a_turn_its_corners_would_sweep_into_a_wall():
    from navigation.footprint import Footprint, footprint_collides

    # a wall 0.26 m behind the axis (outside the 0.15 m circle, inside the 0.257 m sweep)
    grid = build_grid(None, [((-0.36, 0.0), (0.2, 1.5), 0.0)], GridParams(assume_free=True),
                      0.15, (-1.0, -1.0, 1.0, 1.0))  # fmt: skip
    lim = KinematicLimits(max_v=0.26, max_w=1.82, radius_m=0.15)
    sim = UnicycleSim(lim, np.zeros(3))
    assert run_recovery(sim, Spin(math.pi / 2, lim), grid) is NavState.SUCCEEDED  # the circle
    sim = UnicycleSim(lim, np.zeros(3))
    spin = Spin(math.pi / 2, lim, footprint=Footprint.waffle_pi())
    assert run_recovery(sim, spin, grid) is NavState.FAILED and spin.reason == "collision_ahead"
    # stopped 0.3 rad (its look-ahead) before the corner meets the wall, at about 0.44 rad
    assert 0.0 <= sim.pose[2] < 0.2
    assert not footprint_collides(grid, sim.pose, Footprint.waffle_pi())[0]


def test_the_recovery_factory_builds_each_request_with_the_missions_limits_and_footprint():
    """``RecoveryMotions``: a leaf's typed request in, the motion out. The Waffle Pi's Spin by
    the wall above refuses the turn when the navigator plans with the polygon and turns when it
    plans the circle; BackOut gets the polygon either way, and the limits are the factory's."""
    from navigation.api import BackOutRequest, BackUpRequest, SpinRequest, WaitRequest
    from navigation.footprint import Footprint
    from navigation.recovery import RecoveryMotions

    grid = build_grid(None, [((-0.36, 0.0), (0.2, 1.5), 0.0)], GridParams(assume_free=True),
                      0.15, (-1.0, -1.0, 1.0, 1.0))  # fmt: skip
    lim = KinematicLimits(max_v=0.26, max_w=1.2, radius_m=0.15)
    fp = Footprint.waffle_pi()
    polygon, circle = RecoveryMotions(lim, fp), RecoveryMotions(lim, fp, spin_checks_polygon=False)
    spin = polygon(SpinRequest(math.pi / 2))
    assert isinstance(spin, Spin) and spin.footprint is fp and spin.max_w == 1.2
    assert run_recovery(UnicycleSim(lim, np.zeros(3)), spin, grid) is NavState.FAILED
    assert spin.reason == "collision_ahead"
    spin = circle(SpinRequest(math.pi / 2))
    assert spin.footprint is None
    assert run_recovery(UnicycleSim(lim, np.zeros(3)), spin, grid) is NavState.SUCCEEDED
    backup = polygon(BackUpRequest(0.15, 0.05))
    assert isinstance(backup, BackUp) and (backup.distance_m, backup.speed_mps) == (0.15, 0.05)
    wait = circle(WaitRequest(2.0))
    assert isinstance(wait, Wait) and wait.time_allowance_s == 2.0 and wait.limits is lim
    trail = np.array([[-1.0, 0.0], [0.0, 0.0]])
    backout = circle(BackOutRequest(trail, 1.5, 0.08))
    assert isinstance(backout, BackOut) and backout.footprint is fp
    assert (backout.max_distance_m, backout.speed_mps) == (1.5, 0.08)
    assert backout.trail == pytest.approx(trail)
    with pytest.raises(TypeError, match="not a recovery request"):
        polygon("Spin")  # type: ignore[arg-type]
