"""One step of the navigator for the leaves that drive (NavigateTo, NavigateToPose)."""

from __future__ import annotations

from typing import Any

from behaviors.base import MissionBehaviour
from behaviors.world_model import MissionQueries


def step_navigator(node: MissionBehaviour) -> Any:
    """One navigator step from the current pose; None (robot stopped) while there is no
    occupancy grid yet. Shared by the navigation leaves."""
    wm = node.world
    if wm.costmap.grid is None:
        wm.services.robot.stop()
        node.feedback_message = "waiting for the occupancy grid"
        return None
    p = wm.perception.pose
    return wm.services.navigator.update(
        wm.now(), (p.x, p.y, p.yaw), wm.perception.velocity(), wm.costmap.grid
    )


def drive_along(wm: MissionQueries, status: Any) -> None:
    """Send the navigator's command and show it in the live view."""
    wm.services.robot.drive(float(status.v), float(status.w))
    if wm.services.viz is not None:
        wm.services.viz.log_nav(wm.now(), getattr(status, "path", None), status.v, status.w)
