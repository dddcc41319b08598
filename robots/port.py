"""The ``Robot`` port: what the mission needs from a robot, simulated or real.

Two implementations exist: ``sim.robot.SimRobot`` (embedded PyBullet simulator) and
``robots.ros2.driver.Ros2Robot`` (ROS 2 Jazzy). Behaviours and the mission runner only ever see this
interface, so a tree runs unchanged on both.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from core.camera import CameraIntrinsics, RgbdFrame
from core.geometry import Pose2D
from robots.spec import TurtleBot3Spec


@dataclass(frozen=True)
class Odometry:
    """Wheel odometry of ``base_footprint`` in the ``odom`` frame."""

    t: float
    pose: Pose2D
    v_mps: float
    """Measured forward speed."""
    w_radps: float
    """Measured yaw rate."""


class Robot(ABC):
    """A differential-drive robot with an RGB-D camera, driven on its own clock.

    The mission calls ``step(dt)`` once per tick: the simulator advances physics by ``dt``; a real
    robot waits until ``dt`` has passed on its clock while its middleware delivers data.
    """

    spec: TurtleBot3Spec
    intrinsics: CameraIntrinsics

    @property
    def T_base_cam(self) -> np.ndarray:
        """4x4 pose of the perception camera's optical frame in ``base_footprint`` with the head
        level (the frame SLAM and perception work in)."""
        return self.spec.camera.T_base_cam()

    def T_base_cam_at(self, tilt_rad: float) -> np.ndarray:
        """4x4 pose of the perception camera's optical frame in ``base_footprint`` at a tilt
        head angle: level whatever the angle when the head carries only the inspection camera
        (a mast, ``TurtleBot3Spec.perception_on_head``)."""
        return self.spec.T_base_cam(tilt_rad)

    def T_base_inspection_at(self, tilt_rad: float, lift_m: float | None = None) -> np.ndarray:
        """4x4 pose of the inspection camera's optical frame (``capture_image``) in
        ``base_footprint`` at a tilt head angle and a lift position (None: the measured one,
        ``lift_m()``; 0 without a lift): its own mount (a mast, a lift) when it has one, else
        the perception camera's pose (``T_base_cam_at``, one optical centre)."""
        if self.spec.inspection_camera.mount is None:
            return self.T_base_cam_at(tilt_rad)
        lift = self.lift_m() if lift_m is None else float(lift_m)
        return self.spec.T_base_inspection(tilt_rad, lift)

    @property
    def T_base_inspection(self) -> np.ndarray:
        """``T_base_inspection_at`` with the head level and the lift down: what view planning
        plans with (each view adds its own tilt and lift)."""
        return self.T_base_inspection_at(0.0, 0.0)

    @property
    def camera_readout_s(self) -> float:
        """Rolling-shutter readout of the perception colour camera, top row to bottom row (s);
        0 for a global shutter and for a robot that does not report one. The mission's SLAM
        takes it when ``slam.rolling_shutter_s`` is unset."""
        return 0.0

    # --- camera tilt head (``spec.tilt_head``; none on the shipped robots) ------------------
    def tilt_rad(self) -> float:
        """Measured tilt head angle (rad, positive looks up); 0 without a head."""
        return 0.0

    def set_tilt(self, tilt_rad: float) -> None:
        """Command the tilt head to ``tilt_rad`` (position mode, moved at the head's speed
        limit). ValueError without a head, or outside its limits (nothing is clipped silently:
        a view planned for an angle the head cannot reach is a planning error)."""
        head = self.spec.tilt_head
        if head is None:
            raise ValueError(f"set_tilt({tilt_rad:.3f}): this robot has no camera tilt head")
        if not head.min_rad - 1e-9 <= tilt_rad <= head.max_rad + 1e-9:
            raise ValueError(
                f"set_tilt({tilt_rad:.3f}): outside the tilt head's limits "
                f"[{head.min_rad:.3f}, {head.max_rad:.3f}] rad"
            )
        self._command_tilt(head.clamp(tilt_rad))

    def _command_tilt(self, tilt_rad: float) -> None:
        """Send a checked tilt command (implementations with a head override this)."""
        raise ValueError("this robot does not drive its tilt head")

    # --- camera lift (``spec.lift``; none on the shipped robots) -----------------------------
    def lift_m(self) -> float:
        """Measured lift position (m above the inspection camera's mount); 0 without a lift."""
        return 0.0

    def set_lift(self, lift_m: float) -> None:
        """Command the camera lift to ``lift_m`` (position mode, moved at its speed limit).
        ValueError without a lift, or outside its travel."""
        lift = self.spec.lift
        if lift is None:
            raise ValueError(f"set_lift({lift_m:.3f}): this robot has no camera lift")
        if not lift.contains(lift_m):
            raise ValueError(
                f"set_lift({lift_m:.3f}): outside the camera lift's travel [0, {lift.travel_m:.3f}] m"
            )
        self._command_lift(lift.clamp(lift_m))

    def _command_lift(self, lift_m: float) -> None:
        """Send a checked lift command (implementations with a lift override this)."""
        raise ValueError("this robot does not drive its camera lift")

    # --- inspection stream -------------------------------------------------------------------
    def capture_image(self) -> tuple[np.ndarray, CameraIntrinsics] | None:
        """The newest image of the full-resolution colour stream (``spec.inspection_camera``)
        and its intrinsics, taken with the camera where it is now; None when the robot has no
        such stream (captures then store the perception frame)."""
        return None

    def capture_depth(self) -> tuple[np.ndarray, CameraIntrinsics] | None:
        """The newest depth image (m, 0 where none) of the inspection camera, aligned to its
        colour optical frame (``T_base_inspection_at``), with its intrinsics (any size: a
        depth stream is coarser than the colour); None when the inspection camera has no depth
        (the perception frames then carry the only depth). A camera on a mast sees what the
        perception camera on the base cannot, the underside of a cap beam 3 m up: the faces'
        height (``behaviors.viewing.HeightProbe``)."""
        return None

    def capture_intrinsics(self) -> CameraIntrinsics:
        """Intrinsics of the images ``capture_image`` returns (the perception camera's when the
        robot has no inspection stream): what view planning plans with."""
        return self.intrinsics

    def setup(self) -> None:  # noqa: B027 - optional hook
        """Connect to the robot (middleware, simulator). Called once before the first tick."""

    @abstractmethod
    def now(self) -> float:
        """Seconds on the robot's clock."""

    @abstractmethod
    def step(self, dt_s: float) -> None:
        """Advance the robot's clock by ``dt_s`` seconds, applying the last drive command."""

    @abstractmethod
    def get_frame(self) -> RgbdFrame | None:
        """The newest camera frame not yet returned, or None when no new one has arrived."""

    @abstractmethod
    def get_odometry(self) -> Odometry:
        """Latest wheel odometry."""

    @abstractmethod
    def drive(self, v_mps: float, w_radps: float) -> None:
        """Command forward and yaw velocity; held until the next command. Limits are the robot's."""

    def stop(self) -> None:
        """Zero velocity now."""
        self.drive(0.0, 0.0)

    def close(self) -> None:  # noqa: B027 - optional hook
        """Stop the robot and release connections; safe to call more than once."""

    def collisions(self) -> int:
        """Number of collisions so far (simulator only; a real robot reports 0)."""
        return 0

    def ground_truth_pose(self) -> Pose2D | None:
        """True pose of base_footprint in the world frame (simulator only, for evaluation)."""
        return None
