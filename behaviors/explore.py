"""ExploreForColumns: once every known column is done, drive on past the last one to look for
more (the paper stops there; a long viaduct shows its far columns only when the robot gets
closer), and look all around at the exploration goal before giving up (a column beside or behind
the path is not in view while the robot drives ahead)."""

from __future__ import annotations

import math

import numpy as np

from behaviors.base import MissionBehaviour, Status, port


class ExploreForColumns(MissionBehaviour):
    """Navigate to ``step_m`` beyond the farthest known column along ``direction_deg`` (map
    frame; 0 = the robot's start heading), in the middle of the column rows, then turn on the
    spot through ``sweep_deg``. SUCCESS as soon as a new column is mapped; FAILURE when the sweep
    ends (or the goal is unreachable) without one, or the goal lies farther than ``max_range_m``
    from the start."""

    INPUT_PORTS = {
        "step_m": port(float, 4.0, "how far beyond the last column to look"),
        "direction_deg": port(float, 0.0, "direction of the viaduct in the map frame"),
        "max_range_m": port(float, 60.0, "never explore farther than this from the start"),
        "xy_tol_m": port(float, 0.4, "how close to the exploration goal is close enough"),
        "sweep_deg": port(float, 360.0, "turn this far on the spot at the goal (0: none)"),
        "sweep_radps": port(float, 0.5, "turn rate of the sweep (slow enough to keep tracking)"),
    }
    OUTPUT_PORTS: dict = {}

    def initialise(self) -> None:
        wm = self.wm
        cols = wm.columns()
        self._n0 = len(cols)
        a = math.radians(self.inp("direction_deg"))
        axis = np.array([math.cos(a), math.sin(a)])
        if cols:
            centres = np.array([np.asarray(c.box.center_xy, dtype=float) for c in cols])
            along = centres @ axis
            across = centres @ np.array([-axis[1], axis[0]])
            far, mid = float(along.max()), float(across.mean())
        else:
            far = float(np.array([wm.pose.x, wm.pose.y]) @ axis)
            mid = 0.0
        d = far + self.inp("step_m")
        self._goal = (
            float(d * axis[0] - mid * axis[1]),
            float(d * axis[1] + mid * axis[0]),
            a,
        )
        self._sweep_left: float | None = None
        """Radians still to turn at the goal; None while driving there."""
        self._last_yaw = 0.0
        self._give_up = math.hypot(self._goal[0], self._goal[1]) > self.inp("max_range_m")
        if not self._give_up:
            wm.navigator.set_goal(self._goal, self.inp("xy_tol_m"), math.pi)
            # the grid's bounds hold the navigator's goal: rebuild it now, or a goal beyond the
            # known columns lies off the current grid and reads as blocked
            wm.rebuild_grid()
            wm.event(
                "explore", f"looking for more columns at ({self._goal[0]:.1f}, {self._goal[1]:.1f})"
            )

    def update(self) -> Status:
        wm = self.wm
        if self._give_up:
            self.feedback_message = "exploration range reached"
            return Status.FAILURE
        if len(wm.columns()) > self._n0:
            wm.robot.stop()
            wm.event("explore", "new column found")
            return Status.SUCCESS
        p = wm.pose
        if self._sweep_left is not None:
            turned = abs(math.remainder(p.yaw - self._last_yaw, 2 * math.pi))
            self._sweep_left -= turned
            self._last_yaw = p.yaw
            if self._sweep_left <= 0:
                wm.robot.stop()
                self.feedback_message = "no new column"
                return Status.FAILURE
            wm.robot.drive(0.0, self.inp("sweep_radps"))
            return Status.RUNNING
        if wm.grid is None:
            wm.robot.stop()
            return Status.RUNNING
        status = wm.navigator.update(wm.now(), (p.x, p.y, p.yaw), wm.velocity(), wm.grid)
        state = str(status.state)
        if state == "succeeded" and self.inp("sweep_deg") > 0:
            wm.event("explore", "looking around")
            self._sweep_left = math.radians(self.inp("sweep_deg"))
            self._last_yaw = p.yaw
            wm.robot.drive(0.0, self.inp("sweep_radps"))
            return Status.RUNNING
        if state in ("succeeded", "failed"):
            wm.robot.stop()
            self.feedback_message = (
                "no new column" if state == "succeeded" else f"explore: {status.reason}"
            )
            if state == "failed":
                wm.event("explore", f"exploration goal not reached ({status.reason})")
            return Status.FAILURE
        wm.robot.drive(float(status.v), float(status.w))
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        self.stop_robot()
        if new_status == Status.INVALID:
            try:
                self.wm.navigator.cancel()
            except RuntimeError:
                pass
