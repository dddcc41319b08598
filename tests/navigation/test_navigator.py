"""Closed-loop navigation on the unicycle model: the issue's scenes, deadlocks and recoveries."""

import math

import numpy as np
import pytest

from navigation.errors import NavError, NavState
from navigation.limits import KinematicLimits
from navigation.navigator import Navigator, NavParams
from navigation.planner import PlannerParams
from navigation.testing import (
    BoxObstacle,
    UnicycleSim,
    drive,
    standard_recovery,
    standard_scenes,
    yaw_error,
)

LIM = KinematicLimits()  # TurtleBot3 Burger
XY_TOL, YAW_TOL = 0.10, math.radians(5.0)

SCENES = {
    name: (list(sc.obstacles), sc.start, sc.goal, sc.bounds, float(sc.t_max_s))
    for name, sc in standard_scenes().items()
}


def _reached(res, goal) -> bool:
    d = math.hypot(res.pose[0] - goal[0], res.pose[1] - goal[1])
    return d <= XY_TOL and yaw_error(res.pose[2], goal[2]) <= YAW_TOL


@pytest.mark.parametrize("name", list(SCENES))
def test_scene_reached_within_tolerance_without_collision(name):
    obstacles, start, goal, bounds, t_max = SCENES[name]
    sim = UnicycleSim(LIM, np.array(start), list(obstacles))
    nav = Navigator(LIM)
    res = drive(sim, nav, goal, t_max, bounds)
    assert res.status.state is NavState.SUCCEEDED, (res.status.reason, res.pose, res.failures)
    assert _reached(res, goal)
    assert res.collisions == 0
    assert res.failures == []


def test_obstacle_on_path_triggers_immediate_replan():
    obstacles, start, goal, bounds, t_max = SCENES["obstacle_appears"]
    sim = UnicycleSim(LIM, np.array(start), list(obstacles))
    nav = Navigator(LIM, NavParams(replan_period_s=1e9))  # only a blocked path may replan
    res = drive(sim, nav, goal, t_max, bounds)
    assert res.status.state is NavState.SUCCEEDED
    assert nav.planner.searches == 2  # the first plan and the replan when the crate appeared
    assert res.collisions == 0


@pytest.mark.parametrize("name", list(SCENES))
def test_deadlock_detected_within_window_and_recovered(name):
    """The wheels slip for 14 s from t = 3 s (stuck on a cable): the progress checker must fire
    within its 10 s window, the Nav2-style recovery runs and the goal is still reached."""
    obstacles, start, goal, bounds, t_max = SCENES[name]
    stall = (3.0, 17.0)
    sim = UnicycleSim(LIM, np.array(start), list(obstacles), stalls=[stall])
    nav = Navigator(LIM)
    res = drive(sim, nav, goal, t_max + 30.0, bounds, on_failure=standard_recovery())
    assert res.failures, "the stall was not detected"
    t_fail, error = res.failures[0]
    assert error is NavError.PROGRESS_TIMEOUT
    # the last progress pose is at most 0.1 m (0.5 s at full speed) before the stall starts
    assert stall[0] + 10.0 - 0.6 <= t_fail <= stall[0] + 10.0 + 0.2
    assert res.status.state is NavState.SUCCEEDED, (res.status.reason, res.failures)
    assert _reached(res, goal)
    assert res.collisions == 0


def test_straight_line_dwa_deadlocks_at_a_wall_and_is_detected():
    """The paper's set-up (DWA towards a far goal, no global path) stalls in front of a wall; the
    navigator reports it within the checker's window, and with the global planner it arrives."""
    wall = [BoxObstacle((3.0, 0.0), (0.4, 4.0))]
    goal, bounds = (8.0, 0.0, 0.0), (-1.5, -4, 10, 4)
    sim = UnicycleSim(LIM, np.array([0.0, 0.0, 0.0]), list(wall))
    res = drive(sim, Navigator(LIM, NavParams(use_global_planner=False)), goal, 60.0, bounds)
    assert res.status.state is NavState.FAILED
    assert res.status.error in (NavError.PROGRESS_TIMEOUT, NavError.DEADLOCK)
    assert res.t < 3.0 / LIM.max_v + 10.0 + 5.0  # reaching the wall + the window + slack
    assert res.collisions == 0
    sim = UnicycleSim(LIM, np.array([0.0, 0.0, 0.0]), list(wall))
    res = drive(sim, Navigator(LIM), goal, 90.0, bounds)
    assert res.status.state is NavState.SUCCEEDED and _reached(res, goal)


def test_unreachable_goal_reports_no_path_and_blocked_goal_reports_goal_in_collision():
    box = [BoxObstacle((3.0, 0.0), (2.0, 2.0))]
    ring = [
        BoxObstacle((3.0, 1.0), (2.2, 0.2)),
        BoxObstacle((3.0, -1.0), (2.2, 0.2)),
        BoxObstacle((2.0, 0.0), (0.2, 2.2)),
        BoxObstacle((4.0, 0.0), (0.2, 2.2)),
    ]
    bounds = (-1.5, -3, 7, 3)
    res = drive(UnicycleSim(LIM, np.zeros(3), box), Navigator(LIM), (3.0, 0.0, 0.0), 10, bounds)
    assert (res.status.state, res.status.error) == (NavState.FAILED, NavError.GOAL_IN_COLLISION)
    res = drive(UnicycleSim(LIM, np.zeros(3), ring), Navigator(LIM), (3.0, 0.0, 0.0), 10, bounds)
    assert (res.status.state, res.status.error) == (NavState.FAILED, NavError.NO_PATH)
    assert res.t == 0.0  # reported on the first tick, the robot never moved


def test_a_path_round_the_world_fails_as_a_detour_unless_allowed():
    wall = [BoxObstacle((1.0, -1.5), (0.2, 13.0))]  # open only beyond y = 5
    bounds = (-2.0, -9.0, 4.0, 7.5)
    goal = (2.0, 0.0, 0.0)
    res = drive(UnicycleSim(LIM, np.zeros(3), wall), Navigator(LIM), goal, 10, bounds)
    assert (res.status.state, res.status.error) == (NavState.FAILED, NavError.DETOUR)
    assert res.t == 0.0
    free = Navigator(LIM, NavParams(max_detour_factor=0.0))
    res = drive(UnicycleSim(LIM, np.zeros(3), wall), free, goal, 120, bounds)
    assert _reached(res, goal)


def test_rotate_to_goal_in_place_at_the_goal():
    sim = UnicycleSim(LIM, np.array([1.0, 1.0, 0.0]), [])
    res = drive(sim, Navigator(LIM), (1.0, 1.0, -2.5), 20, (-1, -1, 3, 3))
    assert res.status.state is NavState.SUCCEEDED
    assert yaw_error(res.pose[2], -2.5) <= YAW_TOL
    assert math.hypot(res.pose[0] - 1.0, res.pose[1] - 1.0) < 1e-9  # it turned in place
    # 2.5 rad at <= 1.0 rad/s (the navigator's yaw-rate cap) takes at least 2.5 s
    assert 2.5 <= res.t <= 5.0


def test_final_turn_that_cannot_happen_fails_within_the_window():
    sim = UnicycleSim(LIM, np.array([1.0, 1.0, 0.0]), [], stalls=[(0.0, 100.0)])
    res = drive(sim, Navigator(LIM), (1.0, 1.0, 2.0), 30, (-1, -1, 3, 3))
    assert (res.status.state, res.status.error) == (NavState.FAILED, NavError.PROGRESS_TIMEOUT)
    assert 10.0 <= res.t <= 10.3


def test_no_goal_and_cancel():
    nav = Navigator(LIM)
    sim = UnicycleSim(LIM, np.zeros(3), [])
    grid = sim.grid(bounds=(-1, -1, 1, 1))
    st = nav.update(0.0, (0.0, 0.0, 0.0), (0.0, 0.0), grid)
    assert (st.state, st.error, st.v, st.w) == (NavState.FAILED, NavError.NO_GOAL, 0.0, 0.0)
    assert st.reason == "no_goal"  # the readable text of the code
    nav.set_goal((0.5, 0.0, 0.0))
    st = nav.update(0.0, (0.0, 0.0, 0.0), (0.0, 0.0), grid)
    assert (st.state, st.error) == (NavState.RUNNING, NavError.NONE) and st.phase
    nav.cancel()
    assert nav.update(0.1, (0.0, 0.0, 0.0), (0.0, 0.0), grid).error is NavError.CANCELLED


def test_velocity_commands_respect_limits():
    obstacles, start, goal, bounds, t_max = SCENES["goal_15m"]
    sim = UnicycleSim(LIM, np.array(start), list(obstacles))
    nav = Navigator(LIM)
    nav.set_goal(goal)
    grid = sim.grid(bounds=bounds)
    v_prev, w_prev = 0.0, 0.0
    for _ in range(150):
        st = nav.update(sim.t, tuple(sim.pose), sim.velocity(), grid)
        assert 0.0 <= st.v <= LIM.max_v + 1e-9 and abs(st.w) <= NavParams().max_w_radps + 1e-9
        assert abs(st.v - v_prev) <= LIM.acc_v * 0.1 + 1e-6
        assert abs(st.w - w_prev) <= LIM.acc_w * 0.1 + 1e-6
        v_prev, w_prev = sim.velocity()
        sim.step(st.v, st.w, 0.1)


def test_gap_the_local_planner_refuses_is_not_planned_through():
    """A 0.32 m gap passes the grid's inscribed check (cell clearance 0.125 > radius 0.10) but not
    the DWA's margin (0.13). Planning at full resolution, a planner without the margin leads the
    robot into the gap and a deadlock; the Navigator's planner goes around."""
    wall = [BoxObstacle((2.0, 1.66), (0.4, 3.0)), BoxObstacle((2.0, -1.66), (0.4, 3.0))]
    goal, bounds = (4.0, 0.0, 0.0), (-1.0, -4.5, 5.0, 4.5)
    naive = NavParams(planner=PlannerParams(downsample=1, min_clearance_m=1e-6))
    res = drive(UnicycleSim(LIM, np.zeros(3), wall), Navigator(LIM, naive), goal, 90.0, bounds)
    assert (res.status.state, res.status.error) == (NavState.FAILED, NavError.PROGRESS_TIMEOUT)
    fine = NavParams(planner=PlannerParams(downsample=1))
    res = drive(UnicycleSim(LIM, np.zeros(3), wall), Navigator(LIM, fine), goal, 90.0, bounds)
    assert res.status.state is NavState.SUCCEEDED, (res.status.reason, res.failures)
    assert res.failures == [] and res.collisions == 0


def test_goal_behind_a_column_on_a_noisy_point_grid_rebuilt_at_2hz():
    """Mission-like: the grid comes from noisy SLAM-like points (column faces, floor, soffit and
    stray outliers) through the incremental GridBuilder with the trajectory cleared, rebuilt at
    2 Hz as the mission does; the true obstacle (for collisions) is the 1 m column."""
    from mapping.grid import GridBuilder, GridParams

    rng = np.random.default_rng(7)
    n = 4000
    s, side = rng.uniform(-0.5, 0.5, n), rng.integers(0, 4, n)
    fx = np.where(side == 0, 0.5, np.where(side == 2, -0.5, s))
    fy = np.where(side == 1, 0.5, np.where(side == 3, -0.5, s))
    column = np.c_[2.5 + fx, fy, rng.uniform(0, 3.5, n)] + rng.normal(0, 0.01, (n, 3))
    floor = np.c_[rng.uniform(-1, 5, 3000), rng.uniform(-2, 2, 3000), rng.normal(0, 0.01, 3000)]
    soffit = np.c_[rng.uniform(-1, 5, 2000), rng.uniform(-2, 2, 2000), np.full(2000, 4.0)]
    stray = np.c_[rng.uniform(0, 4, 15), rng.uniform(-1.5, 1.5, 15), rng.uniform(0.1, 1.5, 15)]
    stray = stray[np.hypot(stray[:, 0] - 3.6, stray[:, 1]) > 0.4]  # not on the goal itself
    pts = np.vstack([column, floor, soffit, stray])
    builder = GridBuilder(GridParams(), LIM.radius_m, extent=(-10, -10, 10, 10))
    sim = UnicycleSim(LIM, np.zeros(3), [BoxObstacle((2.5, 0.0), (1.0, 1.0))])
    nav = Navigator(LIM)
    goal = (3.6, 0.0, math.pi)
    nav.set_goal(goal, XY_TOL, YAW_TOL)
    traj = [sim.pose[:2].copy()]
    st, k = None, 0
    while sim.t < 90.0:
        if k % 5 == 0:
            grid = builder.build(pts, [], free_xy=np.asarray(traj), free_radius_m=LIM.radius_m)
        k += 1
        st = nav.update(sim.t, tuple(sim.pose), sim.velocity(), grid)
        if st.state is not NavState.RUNNING:
            break
        sim.step(st.v, st.w, 0.1)
        traj.append(sim.pose[:2].copy())
    assert st is not None and st.state is NavState.SUCCEEDED, st and st.reason
    assert math.hypot(sim.pose[0] - goal[0], sim.pose[1] - goal[1]) <= XY_TOL
    assert yaw_error(sim.pose[2], goal[2]) <= YAW_TOL
    assert sim.collisions == 0
    assert builder.full_rebuilds <= 3  # the rest were incremental updates


# --- why it failed: the NavError of each way of failing ------------------------------------------
def test_goal_inside_the_inflation_of_an_obstacle_is_goal_in_collision():
    """The box's +x face is at x = 3.5; a goal 8 cm beyond it lies within the Burger's 0.10 m
    inscribed radius (its 5 cm cell's centre is 7.5 cm from the face): GOAL_IN_COLLISION on the
    first tick; 30 cm beyond it, the goal is reached."""
    box = [BoxObstacle((3.0, 0.0), (1.0, 1.0))]
    bounds = (-1.5, -3, 7, 3)
    res = drive(
        UnicycleSim(LIM, np.zeros(3), box), Navigator(LIM), (3.58, 0.0, math.pi), 10, bounds
    )
    assert (res.status.error, res.t) == (NavError.GOAL_IN_COLLISION, 0.0)
    res = drive(UnicycleSim(LIM, np.zeros(3), box), Navigator(LIM), (3.8, 0.0, math.pi), 90, bounds)
    assert res.status.state is NavState.SUCCEEDED, res.failures


def test_goal_off_the_grid_is_goal_outside_map():
    res = drive(
        UnicycleSim(LIM, np.zeros(3), []), Navigator(LIM), (9.0, 0.0, 0.0), 10, (-1, -2, 7, 2)
    )
    assert res.status.error is NavError.GOAL_OUTSIDE_MAP and res.t == 0.0


def test_a_robot_turning_back_and_forth_on_the_spot_is_a_deadlock():
    """The heading flips +-0.6 rad every tick while the robot stays put (what a deadlocked local
    planner does): the oscillation detector (6 direction changes within 10 s, less than 0.3 m
    net motion) fires at 9 s, before the progress checker's 10 s."""
    sim = UnicycleSim(LIM, np.zeros(3), [])
    grid = sim.grid(bounds=(-2, -2, 4, 2))
    nav = Navigator(LIM)
    nav.set_goal((2.0, 0.0, 0.0))
    st, t = None, 0.0
    for k in range(200):
        st = nav.update(t, (0.0, 0.0, 0.6 if k % 2 else -0.6), (0.0, 0.0), grid)
        if st.state is not NavState.RUNNING:
            break
        t += 0.1
    assert st is not None and st.error is NavError.DEADLOCK
    assert 9.0 - 1e-6 <= t < 10.0


def test_an_obstacle_the_map_did_not_have_walling_the_goal_in_is_blocked_by_unmapped():
    """A ring of crates appears round the goal 2 s in, after the path was planned: the new grid
    blocks the path and no way round is left."""
    ring = [
        BoxObstacle((3.0, 1.0), (2.2, 0.2), appears_at_s=2.0),
        BoxObstacle((3.0, -1.0), (2.2, 0.2), appears_at_s=2.0),
        BoxObstacle((2.0, 0.0), (0.2, 2.2), appears_at_s=2.0),
        BoxObstacle((4.0, 0.0), (0.2, 2.2), appears_at_s=2.0),
    ]
    res = drive(
        UnicycleSim(LIM, np.zeros(3), ring), Navigator(LIM), (3.0, 0.0, 0.0), 20, (-1.5, -3, 7, 3)
    )
    assert res.status.error is NavError.BLOCKED_BY_UNMAPPED
    assert 2.0 <= res.t <= 2.2


WAFFLE_LIM = KinematicLimits(max_v=0.26, max_w=1.82, radius_m=0.15)


def _turn_on_the_spot(nav, grid, goal, t_max=15.0):
    from navigation.footprint import Footprint, footprint_collides

    sim = UnicycleSim(WAFFLE_LIM, np.array([0.0, 0.0, 0.0]), [])
    nav.set_goal(goal, XY_TOL, YAW_TOL)
    poses, ws = [], []
    status = nav.update(sim.t, tuple(sim.pose), sim.velocity(), grid)
    while status.state is NavState.RUNNING and sim.t < t_max:
        sim.step(status.v, status.w, 0.1)
        poses.append(sim.pose.copy())
        ws.append(status.w)
        status = nav.update(sim.t, tuple(sim.pose), sim.velocity(), grid)
    hits = footprint_collides(grid, np.array(poses), Footprint.waffle_pi())
    return status, sim, np.array(ws), int(hits.sum())


def test_the_final_turn_goes_the_way_round_the_waffle_pis_back_is_free():
    # a post 0.22-0.29 m behind the left side (outside the 0.15 m circle and the polygon):
    # the short, clockwise turn onto -2 rad swings the back corner through it
    from mapping.grid import GridParams, build_grid
    from navigation.footprint import Footprint

    grid = build_grid(
        np.array([[-0.12, 0.21, 0.3]]), [], GridParams(assume_free=True), 0.15, (-1, -1, 1, 1)
    )
    goal = (0.0, 0.0, -2.0)
    status, sim, ws, hits = _turn_on_the_spot(Navigator(WAFFLE_LIM), grid, goal)
    assert status.state is NavState.SUCCEEDED and (ws <= 0).all() and hits > 0  # the circle
    nav = Navigator(WAFFLE_LIM, footprint=Footprint.waffle_pi())
    status, sim, ws, hits = _turn_on_the_spot(nav, grid, goal)
    assert status.state is NavState.SUCCEEDED
    assert yaw_error(sim.pose[2], goal[2]) <= YAW_TOL
    assert (ws >= 0).all() and hits == 0  # counter-clockwise, 4.28 rad, nothing touched


@pytest.mark.parametrize(
    "skew_deg, off_m, along_m, fixed",
    [
        (45.0, 0.25, 0.3, True),
        (40.0, 0.19, 0.42, True),
        (30.0, 0.22, 0.4, True),
        (45.0, 0.25, 0.3, False),  # without path_slack_m and standstill_recovery
        (40.0, 0.19, 0.42, False),
    ],
)
def test_a_waffle_pi_beside_a_skewed_column_face_rounds_the_corner(skew_deg, off_m, along_m, fixed):
    # gen:106's no_progress loops: a 0.97 m column skewed against the grid (its outline a
    # staircase of 5 cm cells), the robot beside a face, 0.19-0.25 m out, the next face's goal
    # (0.45 m stand-off) round the corner. Every forward arc there came closer than radius +
    # margin, standing still scored best, and the robot stood until the progress checker fired
    from mapping.grid import GridParams, build_grid

    half, yaw = 0.486, math.radians(skew_deg)
    c, s = math.cos(yaw), math.sin(yaw)

    def pose(x, y, th):
        return (c * x - s * y, s * x + c * y, th + yaw)

    box = BoxObstacle((0.0, 0.0), (2 * half, 2 * half), yaw)
    sim = UnicycleSim(WAFFLE_LIM, np.array(pose(along_m, half + off_m, -0.5)), [box])
    goal = pose(half + 0.45, 0.0, math.pi)
    baseline = NavParams(path_slack_m=0.0, standstill_recovery=False)
    nav = Navigator(WAFFLE_LIM, None if fixed else baseline)
    nav.set_goal(goal, 0.08, 0.1)
    status = None
    while sim.t < 30.0:
        if round(sim.t * 10) % 10 == 0:  # a fresh grid each second, as the mission's
            grid = build_grid(
                None, [box.as_box()], GridParams(assume_free=True), 0.15, (-3, -3, 3, 3)
            )
        status = nav.update(sim.t, tuple(sim.pose), sim.velocity(), grid)
        if status.state is not NavState.RUNNING:
            break
        sim.step(status.v, status.w, 0.1)
    assert status is not None and sim.collisions == 0
    if fixed:
        assert (status.state, status.error) == (NavState.SUCCEEDED, NavError.NONE)
        assert sim.t < 20.0
    else:  # what the mission met: standing until the progress checker fired
        assert (status.state, status.error) == (NavState.FAILED, NavError.PROGRESS_TIMEOUT)
