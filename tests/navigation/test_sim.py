"""Navigation through the simulated TurtleBot3 (PyBullet collisions, acceleration limits)."""

import math

import pytest

from mapping.grid import GridParams, build_grid
from navigation.errors import NavState
from navigation.limits import KinematicLimits
from navigation.navigator import Navigator

pytest.importorskip("pybullet")


@pytest.mark.slow
def test_simrobot_reaches_the_face_goal_behind_a_column_without_collision():
    from sim.robot import SimRobot
    from sim.world import load_world, true_face_goals

    world = load_world("viaduct_2")
    robot = SimRobot(world, seed=0, width=80, height=60)
    try:
        lim = KinematicLimits.from_spec(robot.spec)
        assert (lim.max_v, lim.max_w, lim.radius_m) == (0.22, 2.84, 0.10)
        boxes = [((c.x, c.y), (c.width, c.depth), c.yaw_rad) for c in world.columns]
        grid = build_grid(None, boxes, GridParams(assume_free=True), lim.radius_m, (-3, -6, 8, 6))
        # C1 (3, -2.5), face 0 (+x): the goal is on the far side of the column from the start
        goal = next(g for g in true_face_goals(world, 1.0) if g.column_id == "C1" and g.face == 0)
        nav = Navigator(lim)
        nav.set_goal((goal.x, goal.y, goal.yaw), 0.10, math.radians(5.0))
        state = NavState.RUNNING
        while robot.now() < 90.0 and state is NavState.RUNNING:
            p = robot.ground_truth_pose()
            st = nav.update(robot.now(), (p.x, p.y, p.yaw), robot.velocity, grid)
            state = st.state
            robot.drive(st.v, st.w)
            robot.step(0.1)
        robot.stop()
        robot.step(0.5)
        p = robot.ground_truth_pose()
        assert state is NavState.SUCCEEDED
        assert math.hypot(p.x - goal.x, p.y - goal.y) <= 0.10
        assert abs((p.yaw - goal.yaw + math.pi) % (2 * math.pi) - math.pi) <= math.radians(5.0)
        assert robot.collisions() == 0
    finally:
        robot.close()
