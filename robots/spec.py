"""TurtleBot3 specifications (values from ROBOTIS' turtlebot3 Jazzy configuration files)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class CameraMount:
    """Where the RGB-D camera sits on the robot, relative to ``base_footprint``."""

    x_m: float = 0.04
    """Forward offset of the camera's optical centre from the base centre."""
    y_m: float = 0.0
    """Leftward offset of the optical centre."""
    z_m: float = 0.20
    """Height of the optical centre above the floor (RealSense on the top plate)."""
    pitch_rad: float = 0.0
    """Upward tilt of the optical axis (positive looks up)."""

    def T_base_cam(self) -> np.ndarray:
        """4x4 pose of the camera *optical* frame (x right, y down, z forward) in base_footprint."""
        c, s = np.cos(self.pitch_rad), np.sin(self.pitch_rad)
        # optical axes expressed in base axes for zero pitch: z_opt = +x_base, x_opt = -y_base, y_opt = -z_base
        R0 = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
        # pitch up = rotation about the base's y axis by -pitch
        Ry = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])
        T = np.eye(4)
        T[:3, :3] = Ry @ R0
        T[:3, 3] = [self.x_m, self.y_m, self.z_m]
        return T

    @staticmethod
    def from_T_base_cam(T: np.ndarray) -> CameraMount:
        """The mount of a measured optical-frame pose in base_footprint (e.g. from ``/tf_static``):
        position and the optical axis' upward tilt; roll and yaw of the camera, which this model
        does not hold, are dropped (compare ``T_base_cam()`` with ``T`` to see how much)."""
        T = np.asarray(T, dtype=float)
        z_opt = T[:3, 2]  # the optical axis in base axes
        pitch = float(np.arctan2(z_opt[2], np.hypot(z_opt[0], z_opt[1])))
        x, y, z = (float(v) for v in T[:3, 3])
        return CameraMount(x_m=x, y_m=y, z_m=z, pitch_rad=pitch)


@dataclass(frozen=True)
class TurtleBot3Spec:
    """Kinematic and geometric facts of one TurtleBot3 model."""

    model: str
    """``burger`` or ``waffle_pi``."""
    wheel_radius_m: float
    wheel_separation_m: float
    max_linear_mps: float
    max_angular_radps: float
    footprint_radius_m: float
    """Radius Nav2 uses for the robot's footprint."""
    max_linear_accel_mps2: float = 2.5
    """Linear acceleration limit (TurtleBot3 DWB ``acc_lim_x``)."""
    max_angular_accel_radps2: float = 3.2
    """Angular acceleration limit (TurtleBot3 DWB ``acc_lim_theta``)."""
    mass_kg: float = 1.0
    height_m: float = 0.192
    camera: CameraMount = field(default_factory=CameraMount)

    @staticmethod
    def burger() -> TurtleBot3Spec:
        return TurtleBot3Spec(
            model="burger",
            wheel_radius_m=0.033,
            wheel_separation_m=0.160,
            max_linear_mps=0.22,
            max_angular_radps=2.84,
            footprint_radius_m=0.10,
            mass_kg=1.0,
            height_m=0.192,
        )

    @staticmethod
    def waffle_pi() -> TurtleBot3Spec:
        return TurtleBot3Spec(
            model="waffle_pi",
            wheel_radius_m=0.033,
            wheel_separation_m=0.287,
            max_linear_mps=0.26,
            max_angular_radps=1.82,
            footprint_radius_m=0.15,
            mass_kg=1.8,
            height_m=0.141,
        )

    @staticmethod
    def by_name(model: str) -> TurtleBot3Spec:
        """Spec by model name (``burger``, ``waffle_pi`` or ``waffle``)."""
        key = model.lower().replace("-", "_")
        if key == "burger":
            return TurtleBot3Spec.burger()
        if key in ("waffle_pi", "waffle"):
            return TurtleBot3Spec.waffle_pi()
        raise ValueError(f"unknown TurtleBot3 model {model!r} (expected burger or waffle_pi)")
