"""Navigation without Nav2: global planner on the occupancy grid, DWA local planner, progress
(deadlock) and oscillation checks, recovery motions, the Navigator that ties them together, its
typed outcomes (``NavState``, ``NavError``) and viewpoint regions (``viewpoints``).

Pure: numpy and scipy only (plus ``mapping.grid`` for the grid it plans on). Callers build
``KinematicLimits`` from their robot's spec (``KinematicLimits.from_spec(TurtleBot3Spec.burger())``).
"""

from navigation.dwa import DwaParams, DwaPlanner, DwaResult
from navigation.errors import NavError, NavState, parse_codes
from navigation.limits import KinematicLimits
from navigation.navigator import Navigator, NavParams, NavStatus
from navigation.planner import GlobalPlanner, PlannerParams, cost_from, path_blocked, plan_path
from navigation.progress import OscillationDetector, OscillationParams, ProgressChecker
from navigation.recovery import BackUp, Spin, Wait, rotate_command, wrap_angle
from navigation.viewpoints import (
    RegionParams,
    Viewpoint,
    ViewpointChoice,
    ViewpointRegion,
    choose_viewpoint,
)

__all__ = [
    "BackUp",
    "DwaParams",
    "DwaPlanner",
    "DwaResult",
    "GlobalPlanner",
    "KinematicLimits",
    "NavError",
    "NavParams",
    "NavState",
    "NavStatus",
    "Navigator",
    "OscillationDetector",
    "OscillationParams",
    "PlannerParams",
    "ProgressChecker",
    "RegionParams",
    "Spin",
    "Viewpoint",
    "ViewpointChoice",
    "ViewpointRegion",
    "Wait",
    "choose_viewpoint",
    "cost_from",
    "parse_codes",
    "path_blocked",
    "plan_path",
    "rotate_command",
    "wrap_angle",
]
