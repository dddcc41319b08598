"""TurtleBot3 specifications (values from ROBOTIS' turtlebot3 Jazzy configuration files), the
camera mount, an optional camera tilt head, an optional camera mast and the full-resolution
inspection camera.

Without a mast the perception camera and the inspection stream share one optical centre (the
D435's), on the tilt head when there is one. A mast (``TurtleBot3Spec.with_mast``) carries the
inspection camera alone (``InspectionCamera.mount``) and the tilt head with it; the perception
camera stays on the base, level, where SLAM sees the floor."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from core.camera import CameraIntrinsics

MAX_CAMERA_MAST_M = 2.0
"""Tallest camera mast ``TurtleBot3Spec.with_mast`` accepts: a 2 m pole on a 1-1.8 kg base is
already far beyond what it can carry steadily; above it the model is not a TurtleBot3."""

D435_COLOR_DISTORTION: tuple[float, float, float, float, float] = (0.13, -0.26, 0.001, 0.001, 0.0)
"""Plumb-bob (k1, k2, p1, p2, k3) of a D435-class colour lens, on normalised coordinates.
librealsense publishes zeros for the D400 colour stream (its images are not rectified; the
coefficients are not stored); an OpenCV calibration of such a lens finds a mild profile of this
size (up to ~2 px at 640x480). An assumed typical value, not a unit's calibration."""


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

    def T_base_cam(self, tilt_rad: float = 0.0) -> np.ndarray:
        """4x4 pose of the camera *optical* frame (x right, y down, z forward) in base_footprint,
        the optical axis tilted up by a further ``tilt_rad`` (a tilt head's joint angle) about
        the optical centre."""
        pitch = self.pitch_rad + float(tilt_rad)
        c, s = np.cos(pitch), np.sin(pitch)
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
class TiltHead:
    """A camera tilt head: one revolute joint (a Dynamixel XL430-class servo in position mode)
    turning the camera up about its optical centre's horizontal axis. Angles in radians,
    positive looks up, 0 is the mount's own pitch (level on a TurtleBot3)."""

    min_rad: float = math.radians(-10.0)
    """Lowest joint angle (the servo's configured limit)."""
    max_rad: float = math.radians(60.0)
    """Highest joint angle: the camera looks 60 deg up."""
    max_speed_radps: float = 1.0
    """Joint speed limit (profile velocity); an XL430 does about 6 rad/s unloaded."""
    tolerance_rad: float = math.radians(0.5)
    """A position command counts as reached when the measured angle is this close."""
    joint_name: str = "camera_tilt_joint"
    """Name of the joint in ``/joint_states`` and the controller's joint list."""

    def __post_init__(self) -> None:
        if not self.min_rad <= 0.0 <= self.max_rad:
            raise ValueError(
                f"TiltHead limits [{self.min_rad}, {self.max_rad}] rad must include 0 (level)"
            )
        if not self.max_speed_radps > 0:
            raise ValueError(f"TiltHead.max_speed_radps {self.max_speed_radps}: must be > 0")
        if not self.tolerance_rad > 0:
            raise ValueError(f"TiltHead.tolerance_rad {self.tolerance_rad}: must be > 0")

    def clamp(self, tilt_rad: float) -> float:
        """``tilt_rad`` within the joint limits."""
        return float(min(max(float(tilt_rad), self.min_rad), self.max_rad))


@dataclass(frozen=True)
class CameraLift:
    """A camera lift: one prismatic joint (a vertical linear axis on a mast) that carries the
    inspection camera, and the tilt head under it when there is one, from its mount's height
    (0) up to ``travel_m``. The perception camera stays on the base. One camera height cannot
    image a 3.1 m face at 2 mm/px *and* its bottom metre at 1 mm/px (the fine band wants the
    camera low, the cap wants it high: docs/inspection-coverage.md); a lift gives both."""

    travel_m: float = 1.35
    """Highest position above the mount (the mount's height, 0.2 m on a TurtleBot3, plus
    this: 1.55 m)."""
    max_speed_mps: float = 0.2
    """Joint speed limit (a belt-driven linear axis)."""
    tolerance_m: float = 0.005
    """A position command counts as reached when the measured position is this close."""
    joint_name: str = "camera_lift_joint"
    """Name of the joint in ``/joint_states`` and the controller's joint list."""

    def __post_init__(self) -> None:
        if not 0.0 < self.travel_m <= MAX_CAMERA_MAST_M:
            raise ValueError(
                f"CameraLift.travel_m {self.travel_m!r}: must be above 0 and at most "
                f"{MAX_CAMERA_MAST_M:g} m"
            )
        if not self.max_speed_mps > 0:
            raise ValueError(f"CameraLift.max_speed_mps {self.max_speed_mps}: must be > 0")
        if not self.tolerance_m > 0:
            raise ValueError(f"CameraLift.tolerance_m {self.tolerance_m}: must be > 0")

    def contains(self, lift_m: float) -> bool:
        """Whether ``lift_m`` lies within the travel (to a micrometre)."""
        return -1e-6 <= float(lift_m) <= self.travel_m + 1e-6

    def clamp(self, lift_m: float) -> float:
        """``lift_m`` within the travel."""
        return float(min(max(float(lift_m), 0.0), self.travel_m))


@dataclass(frozen=True)
class InspectionCamera:
    """The full-resolution colour stream the inspection images are taken with (perception keeps
    its smaller frames). Defaults: the RealSense D435's colour sensor at 1920x1080, 69 deg
    horizontal field of view, at the same optical centre as the perception camera."""

    width: int = 1920
    height: int = 1080
    hfov_rad: float = math.radians(69.0)
    mount: CameraMount | None = None
    """Where the inspection camera sits when it has a mount of its own (a mast,
    ``TurtleBot3Spec.with_mast``); the tilt head then turns it alone. None: at the perception
    camera's optical centre (``TurtleBot3Spec.camera``), both on the head."""

    def __post_init__(self) -> None:
        if self.width < 1 or self.height < 1:
            raise ValueError(f"InspectionCamera {self.width}x{self.height}: sides must be >= 1")
        if not 0.0 < self.hfov_rad < math.pi:
            raise ValueError(f"InspectionCamera.hfov_rad {self.hfov_rad}: must be in (0, pi)")

    def intrinsics(self) -> CameraIntrinsics:
        """Pinhole intrinsics of the stream (square pixels, centred principal point)."""
        return CameraIntrinsics.from_hfov(self.width, self.height, self.hfov_rad)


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
    tilt_head: TiltHead | None = None
    """The camera's tilt head; None (the shipped robots): the camera is fixed on its mount."""
    inspection_camera: InspectionCamera = field(default_factory=InspectionCamera)
    """The full-resolution colour stream of ``Robot.capture_image``."""
    lift: CameraLift | None = None
    """The inspection camera's lift (``with_lift``); None: it stays at its mount's height."""
    camera_distortion: tuple[float, float, float, float, float] = D435_COLOR_DISTORTION
    """Plumb-bob lens distortion (k1, k2, p1, p2, k3) of the perception camera: what the
    simulator renders through (with its realistic sensor on) and publishes in its intrinsics."""

    @property
    def inspection_mount(self) -> CameraMount:
        """Where the inspection camera sits: its own mount (a mast), else the perception
        camera's."""
        return self.inspection_camera.mount or self.camera

    @property
    def perception_on_head(self) -> bool:
        """Whether the tilt head turns the perception camera: with a head and no separate
        inspection mount (the shared optical centre). With a mast the head turns only the
        inspection camera and the perception camera stays level. False without a head."""
        return self.tilt_head is not None and self.inspection_camera.mount is None

    def T_base_cam(self, tilt_rad: float = 0.0) -> np.ndarray:
        """4x4 pose of the perception camera's optical frame in base_footprint with the tilt
        head at ``tilt_rad``: tilted only where the head carries it (``perception_on_head``;
        without a head the angle is taken as given, 0 on a robot that reports one)."""
        on_head = self.tilt_head is None or self.perception_on_head
        return self.camera.T_base_cam(float(tilt_rad) if on_head else 0.0)

    def T_base_inspection(self, tilt_rad: float = 0.0, lift_m: float = 0.0) -> np.ndarray:
        """4x4 pose of the inspection camera's optical frame in base_footprint with the tilt
        head at ``tilt_rad`` (the head always carries it) and the lift at ``lift_m`` (its mount
        raised that much; 0 without a lift)."""
        T = self.inspection_mount.T_base_cam(tilt_rad)
        if lift_m:
            T[2, 3] += float(lift_m)
        return T

    def with_lift(self, lift: CameraLift | None = None) -> TurtleBot3Spec:
        """The same robot with its inspection camera (and the tilt head, if any) on a lift
        (default travel 1.35 m) from its mount's height: the inspection camera gets a mount of
        its own there (as on a mast, ``with_mast``), so the perception camera stays on the
        base, level, whatever the head and the lift do."""
        mount = self.inspection_mount
        cam = replace(self.inspection_camera, mount=mount)
        return replace(self, inspection_camera=cam, lift=lift or CameraLift())

    def with_tilt_head(self, head: TiltHead | None = None) -> TurtleBot3Spec:
        """The same robot with a tilt head (default limits) under its camera (under the
        inspection camera alone on a mast)."""
        return replace(self, tilt_head=head or TiltHead())

    def with_mast(self, mast_m: float) -> TurtleBot3Spec:
        """The same robot with its inspection camera raised ``mast_m`` metres on a vertical
        mast (on the tilt head if there is one): ``InspectionCamera.mount`` becomes the
        perception camera's mount (or the inspection camera's own, on a second call) with its
        height grown by ``mast_m``, forward offset and pitch unchanged. The perception camera
        (SLAM, segmentation, ``Robot.T_base_cam``) stays on the base, level; the head no longer
        turns it. ``0 <= mast_m <= MAX_CAMERA_MAST_M``; 0 returns the robot unchanged (no
        mast: one optical centre)."""
        m = float(mast_m)
        if not 0.0 <= m <= MAX_CAMERA_MAST_M:
            raise ValueError(f"camera mast {mast_m!r}: must be 0 to {MAX_CAMERA_MAST_M:g} m")
        if m == 0.0:
            return self
        base = self.inspection_mount
        mount = replace(base, z_m=base.z_m + m)
        return replace(self, inspection_camera=replace(self.inspection_camera, mount=mount))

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
        """Spec by model name (``burger``, ``waffle_pi`` or ``waffle``); a ``_tilt`` suffix
        (``burger_tilt``) adds the tilt head."""
        key = model.lower().replace("-", "_")
        if key.endswith("_tilt"):
            return TurtleBot3Spec.by_name(key[: -len("_tilt")]).with_tilt_head()
        if key == "burger":
            return TurtleBot3Spec.burger()
        if key in ("waffle_pi", "waffle"):
            return TurtleBot3Spec.waffle_pi()
        raise ValueError(f"unknown TurtleBot3 model {model!r} (expected burger or waffle_pi)")
