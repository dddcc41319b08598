"""navigation.recovery: spin, back-up and wait, bounded in time and collision-checked."""

import math

import numpy as np

from mapping.grid import GridParams, build_grid
from navigation.errors import NavState
from navigation.limits import KinematicLimits
from navigation.recovery import BackUp, Spin, Wait, rotate_command
from navigation.testing import BoxObstacle, UnicycleSim, run_recovery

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
