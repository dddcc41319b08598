"""Navigation without Nav2: global planner on the occupancy grid, DWA local planner, progress
(deadlock) and oscillation checks, recovery motions, and the Navigator that ties them together.

Pure: numpy and scipy only (plus ``mapping.grid`` for the grid it plans on). Callers build
``KinematicLimits`` from their robot's spec (``KinematicLimits.from_spec(TurtleBot3Spec.burger())``).
"""

from navigation.dwa import DwaParams, DwaPlanner, DwaResult
from navigation.limits import KinematicLimits
from navigation.navigator import Navigator, NavParams, NavStatus
from navigation.planner import GlobalPlanner, PlannerParams, path_blocked, plan_path
from navigation.progress import OscillationDetector, OscillationParams, ProgressChecker
from navigation.recovery import BackUp, Spin, Wait, rotate_command, wrap_angle

__all__ = [
    "BackUp",
    "DwaParams",
    "DwaPlanner",
    "DwaResult",
    "GlobalPlanner",
    "KinematicLimits",
    "NavParams",
    "NavStatus",
    "Navigator",
    "OscillationDetector",
    "OscillationParams",
    "PlannerParams",
    "ProgressChecker",
    "Spin",
    "Wait",
    "path_blocked",
    "plan_path",
    "rotate_command",
    "wrap_angle",
]
