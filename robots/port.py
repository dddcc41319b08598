"""The ``Robot`` port: what the mission needs from a robot, simulated or real.

Two implementations exist: ``sim.robot.SimRobot`` (embedded PyBullet simulator) and
``robots.ros2.driver.Ros2Robot`` (ROS 2 Jazzy). Behaviours and the mission runner only ever see this
interface, so a tree runs unchanged on both.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from core.geometry import Pose2D
from perception.camera import CameraIntrinsics, RgbdFrame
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
        """4x4 pose of the camera optical frame in ``base_footprint``."""
        return self.spec.camera.T_base_cam()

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
