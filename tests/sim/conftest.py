"""Fixtures shared by the simulator tests."""

import pytest

from sim.world import parse_world

WALL = """\
name: wall
seed: 0
bridge:
  deck: {x: 0.0, y: 0.0, length: 20.0, width: 10.0, soffit: 4.0}
  columns:
    - {id: W, x: 3.0, y: 0.0, width: 1.0, depth: 4.0}
robot: {model: burger, x: 0.0, y: 0.0, yaw_deg: 0}
camera: {width: 64, height: 48, hfov_deg: 60, rate_hz: 10}
"""


@pytest.fixture(scope="module")
def wall_world():
    """One 1 x 4 m column 3 m ahead of a burger at the origin."""
    return parse_world(WALL, "wall.yaml")
