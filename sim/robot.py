"""The simulated TurtleBot3 with an RGB-D camera: implements the ``Robot`` port.

Motion is differential drive integrated at ``physics_hz`` with the spec's velocity and acceleration
limits; PyBullet checks the robot's collision cylinder against the static bodies and the obstacles
after every sub-step (a blocked move is undone, the wheels keep turning, so odometry drifts as on a
real robot), and counts contact onsets, each recorded as a ``CollisionEvent`` (when, what was
hit, where, at which command). Wheel odometry integrates noisy encoder increments with
per-run wheel-radius errors and slip. Camera frames are due every ``1 / rate_hz`` on the sim clock;
the pose (and the tilt head's angle) is latched when a frame is due and the image is ray-cast
only when ``get_frame()`` asks. A tilt head (``spec.tilt_head``, or ``SimParams.tilt_head``)
turns the camera about its optical centre, moving towards its command at the joint's speed limit
every sub-step. ``capture_image()`` ray-casts one image of the inspection camera
(``spec.inspection_camera``, 1920x1080 by default) from where it is now. On a camera mast
(``SimParams.camera_mast_m``) the inspection camera and the head ride on the mast and the
perception frames stay level at the base's mount (``TurtleBot3Spec.with_mast``).
Everything is deterministic for a given world, seed and command sequence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from core.camera import CameraIntrinsics, RgbdFrame
from core.geometry import wrap_angle
from core.labels import LABEL_NAMES, Label
from robots.port import Odometry, Pose2D, Robot
from robots.spec import MAX_CAMERA_MAST_M, CameraLift, TiltHead, TurtleBot3Spec
from sim._pybullet import connect_direct, pb
from sim.render import GROUND_SAMPLES, SLANT_SAMPLES, RaycastRenderer
from sim.scene import Primitive, SceneMesh, _Builder, add_clutter, bake_lighting, build_scene_cached
from sim.sensor import CameraMotion, SensorModel, SensorParams
from sim.textures import build_atlas
from sim.world import Clutter, World, load_world


@dataclass(frozen=True)
class OdometryNoise:
    """Wheel-odometry error model (fractions of wheel travel)."""

    wheel_radius_sigma: float = 0.001
    """Per-run relative error of each wheel's radius as odometry believes it (drawn once)."""
    encoder_sigma: float = 0.02
    """White relative noise on each encoder increment."""
    slip: float = 0.01
    """Mean fraction of wheel travel lost to slip (the robot moves less than the wheels turn)."""
    slip_sigma: float = 0.01
    """Spread of the slip, redrawn every second."""
    heading: str = "imu"
    """Where odometry's turn comes from: ``"imu"``, the TurtleBot3's own (turtlebot3_node's
    ``odometry.use_imu: true``: the distance from the wheels, the turn from the IMU's gyro), or
    ``"wheels"``, the difference of the wheels (their radius errors and noise then turn it)."""
    gyro_scale_sigma: float = 0.003
    """Per-run relative scale error of the gyro (drawn once)."""
    gyro_bias_sigma_radps: float = 1.7e-4
    """Per-run gyro bias left after the start-up calibration (0.01 deg/s), drawn once."""
    gyro_noise_radps_rthz: float = 2.6e-4
    """Gyro rate noise density (0.015 deg/s/sqrt(Hz), an ICM-20648-class MEMS gyro)."""

    def __post_init__(self) -> None:
        if self.heading not in ("imu", "wheels"):
            raise ValueError(f"OdometryNoise.heading {self.heading!r}: expected 'imu' or 'wheels'")

    @staticmethod
    def none() -> OdometryNoise:
        return OdometryNoise(
            wheel_radius_sigma=0.0,
            encoder_sigma=0.0,
            slip=0.0,
            slip_sigma=0.0,
            gyro_scale_sigma=0.0,
            gyro_bias_sigma_radps=0.0,
            gyro_noise_radps_rthz=0.0,
        )


TILT_MIN_DEG = round(math.degrees(TiltHead().min_rad), 6)
"""The shipped tilt head's lowest angle (deg), ``SimParams.tilt_min_deg``'s default."""


@dataclass(frozen=True)
class SimParams:
    physics_hz: float = 240.0
    """Integration and collision-check rate."""
    odometry: OdometryNoise = field(default_factory=OdometryNoise)
    depth_noise_per_m2: float = 0.0
    """Depth noise sigma = this x depth^2 (RealSense-like; 0.001 is typical), 0 = exact."""
    rgb_noise_sigma: float = 0.0
    """Gaussian pixel noise on the colour image, in 8-bit units."""
    render_threads: int = 2
    """Threads for the ray cast and shading (the image does not depend on it)."""
    ground_samples: tuple[int, int] = GROUND_SAMPLES
    """Rays per pixel on the floor (across, along the image columns), averaged as a camera pixel
    integrates its footprint; (1, 1) renders one ray per pixel (``sim.render``)."""
    slant_samples: int = SLANT_SAMPLES
    """Rays per pixel on a mesh surface seen at a grazing angle (column faces beside the view),
    along the footprint's long axis; 1 renders one ray (``sim.render``)."""
    tilt_head: bool = False
    """Mount the camera on a tilt head (``robots.spec.TiltHead`` defaults: -10..60 deg, 1 rad/s)
    when the robot's spec has none."""
    tilt_min_deg: float = TILT_MIN_DEG
    """The tilt head's lowest angle (deg, negative looks down), above -90 to 0: a value other
    than the shipped head's -10 replaces the lower limit of the robot's head, whichever way it
    got one (``tilt_head``, or a spec with a head); no effect without a head."""
    camera_mast_m: float = 0.0
    """Raise the inspection camera (and the tilt head, if there is one) this many metres on a
    mast (``TurtleBot3Spec.with_mast``): 0 (the TurtleBot3's own mount, 0.2 m above the floor,
    shared with the perception camera) to 2 m. The perception camera stays on the base, level."""
    camera_lift_m: float = 0.0
    """Put the inspection camera (and the tilt head, if there is one) on a lift of this travel
    (``TurtleBot3Spec.with_lift``, ``robots.spec.CameraLift`` defaults otherwise: 0.2 m/s), from
    its mount's height (the mast's top when there is one) up: 0 (no lift) to 2 m. The view plans
    then choose a camera height per image; the perception camera stays on the base."""
    sensor_realism: bool = True
    """The realistic sensor (``sim.sensor``): lens distortion, motion blur and rolling shutter
    from the robot's motion, the RealSense D435's depth, exposure and white-balance drift,
    vignetting, noise and compression; False renders the clean frame
    (``--set robot.sim.sensor_realism=false``)."""
    sensor: SensorParams = field(default_factory=SensorParams)
    """The realistic sensor's parameters (``sim.sensor.SensorParams``)."""

    def __post_init__(self) -> None:
        if not -90.0 < self.tilt_min_deg <= 0.0:
            raise ValueError(
                f"SimParams.tilt_min_deg {self.tilt_min_deg!r}: must be above -90 and at most 0"
            )
        if not 0.0 <= self.camera_mast_m <= MAX_CAMERA_MAST_M:
            raise ValueError(
                f"SimParams.camera_mast_m {self.camera_mast_m!r}: must be 0 to {MAX_CAMERA_MAST_M:g} m"
            )
        if not 0.0 <= self.camera_lift_m <= MAX_CAMERA_MAST_M:
            raise ValueError(
                f"SimParams.camera_lift_m {self.camera_lift_m!r}: must be 0 to {MAX_CAMERA_MAST_M:g} m"
            )


SimOptions = SimParams
"""The former name of ``SimParams`` (kept so that existing scripts still import it)."""


CONTACT_RELEASE_M = 0.01
"""A contact ends (and a new one may be counted) once the robot is this far from the body."""


@dataclass(frozen=True)
class CollisionEvent:
    """One contact onset: the robot's footprint cylinder met a body it was not touching."""

    t_s: float
    """Sim time of the sub-step the contact began in."""
    body: str
    """What was hit: ``column C3``, ``clutter 2 (box, nonbridge)`` (the world file's clutter
    list, from 0), ``obstacle 0`` (``add_obstacle``), ``wall``, ``building`` or ``tree``."""
    pose: Pose2D
    """The robot's true pose (world) after the blocked sub-step: where it stopped."""
    cmd: tuple[float, float]
    """The (v m/s, w rad/s) commanded then (after the robot's limits)."""
    velocity: tuple[float, float]
    """The robot's (v, w) then (after the acceleration limits)."""
    contact_xy: tuple[float, float]
    """The body's point nearest to the robot (world)."""
    depth_m: float
    """How far the blocked move would have gone into the body (m, > 0)."""


FRAMES, CAPTURE, CAPTURE_DEPTH = "frames", "capture", "capture_depth"
"""The simulated camera streams, each with a renderer of its own size: the perception frames,
the inspection images, the inspection camera's depth."""

INSPECTION_DEPTH_WIDTH = 320
"""Columns of ``SimRobot.capture_depth``'s image (the inspection camera's aspect ratio)."""


def _integrate(
    x: float, y: float, yaw: float, ds: float, dyaw: float
) -> tuple[float, float, float]:
    """Exact arc integration of a planar pose."""
    if abs(dyaw) < 1e-9:
        return x + ds * math.cos(yaw), y + ds * math.sin(yaw), yaw
    r = ds / dyaw
    return (
        x + r * (math.sin(yaw + dyaw) - math.sin(yaw)),
        y - r * (math.cos(yaw + dyaw) - math.cos(yaw)),
        wrap_angle(yaw + dyaw),
    )


class SimRobot(Robot):
    """A TurtleBot3 (Burger or Waffle Pi) in a world file, with its RGB-D camera."""

    def __init__(
        self,
        world: World | str,
        seed: int = 0,
        width: int | None = None,
        height: int | None = None,
        spec: TurtleBot3Spec | None = None,
        options: SimParams | None = None,
    ) -> None:
        self.world = world if isinstance(world, World) else load_world(world)
        self.seed = seed
        self.options = options or SimParams()
        self.spec = spec or TurtleBot3Spec.by_name(self.world.robot.model)
        if self.options.tilt_head and self.spec.tilt_head is None:
            self.spec = self.spec.with_tilt_head()
        head = self.spec.tilt_head
        if head is not None and self.options.tilt_min_deg != TILT_MIN_DEG:
            low = math.radians(self.options.tilt_min_deg)
            self.spec = self.spec.with_tilt_head(replace(head, min_rad=low))
        if self.options.camera_mast_m > 0:
            self.spec = self.spec.with_mast(self.options.camera_mast_m)
        if self.options.camera_lift_m > 0:
            self.spec = self.spec.with_lift(CameraLift(travel_m=self.options.camera_lift_m))
        self._lift = 0.0
        """True (and measured) camera lift position, m."""
        self._lift_cmd = 0.0
        self._tilt = 0.0
        """True (and measured) tilt head angle, rad."""
        self._tilt_cmd = 0.0
        self._renderers: dict[str, RaycastRenderer] = {}
        """The ray caster of each stream (``FRAMES``, ``CAPTURE``, ``CAPTURE_DEPTH``), built on
        first use at that stream's size."""
        self._stale: set[str] = set()
        """Streams whose renderer has not seen the scene's last change (an obstacle added,
        moved or removed)."""
        self._depth_sensor: SensorModel | None = None
        self._last_capture_T: np.ndarray | None = None
        cam = self.world.camera
        self.rate_hz = cam.rate_hz
        if width is not None and height is None:
            height = max(1, round(width * cam.height / cam.width))
        if height is not None and width is None:
            width = max(1, round(height * cam.width / cam.height))
        self.intrinsics = CameraIntrinsics.from_hfov(
            width or cam.width, height or cam.height, cam.hfov_rad
        )
        o = self.options
        if o.sensor_realism and o.sensor.lens_distortion:
            self.intrinsics = replace(self.intrinsics, distortion=self.spec.camera_distortion)
        self._sensor = SensorModel(o.sensor, self.intrinsics, seed) if o.sensor_realism else None
        self._capture_sensor: SensorModel | None = None
        self._tilt_rate = 0.0
        """The tilt head's angular speed over the last sub-step, rad/s."""
        self._rng_odom = np.random.default_rng([seed, 1])
        self._rng_cam = np.random.default_rng([seed, 2])
        self._rng_depth = np.random.default_rng([seed, 3])
        """The inspection depth stream's noise (its own: calling it leaves the frames' as they were)."""
        self._base_mesh = build_scene_cached(self.world)
        self._atlas = build_atlas(self.world.seed)
        self._obstacles: dict[int, tuple[Clutter, int]] = {}
        self._obstacle_mesh: dict[int, tuple[Clutter, SceneMesh]] = {}
        """Each obstacle's mesh, lit once where it was added; moves only transform it."""
        self._next_obstacle = 0
        self._client = connect_direct()
        self._bodies: list[tuple[int, np.ndarray, float]] = []  # (body id, centre xy, radius)
        self._body_arrays: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        for prim in self._base_mesh.primitives:
            self._add_body(prim)
        r = self.spec.footprint_radius_m
        shape = pb.createCollisionShape(
            pb.GEOM_CYLINDER, radius=r, height=self.spec.height_m, physicsClientId=self._client
        )
        self._robot = pb.createMultiBody(0.0, shape, -1, [0, 0, 0], physicsClientId=self._client)
        start = self.world.robot
        self._start = Pose2D(start.x, start.y, start.yaw_rad)
        self._sub_dt = 1.0 / self.options.physics_hz
        noise = self.options.odometry
        self._radius_err = 1.0 + self._rng_odom.normal(0.0, noise.wheel_radius_sigma, 2)
        self._rng_gyro = np.random.default_rng([seed, 3])
        self._gyro_scale = 1.0 + self._rng_gyro.normal(0.0, noise.gyro_scale_sigma)
        self._gyro_bias = float(self._rng_gyro.normal(0.0, noise.gyro_bias_sigma_radps))
        self._reset_state(self._start)
        self._odom = (0.0, 0.0, 0.0)
        self._odom_vel = (0.0, 0.0)
        self._n_sub = 0
        self._clock = 0.0
        self._collisions = 0
        self._touching: set[int] = set()
        self._events: list[CollisionEvent] = []
        self._body_names = {
            body: self._prim_name(prim)
            for (body, _, _), prim in zip(self._bodies, self._base_mesh.primitives)
        }
        self._slip = noise.slip
        self._next_frame = 0
        self._pending: tuple[float, Pose2D, float, CameraMotion] | None = None
        self._last_frame_pose = self._start
        self._last_frame_tilt = 0.0
        self._closed = False
        self._latch_frame()

    # ----------------------------------------------------------------------------------------
    # bodies

    def _add_body(self, prim: Primitive) -> int:
        c = self._client
        if prim.kind == "box":
            shape = pb.createCollisionShape(
                pb.GEOM_BOX, halfExtents=[s / 2 for s in prim.size], physicsClientId=c
            )
        else:
            shape = pb.createCollisionShape(
                pb.GEOM_CYLINDER, radius=prim.size[0] / 2, height=prim.size[2], physicsClientId=c
            )
        orn = pb.getQuaternionFromEuler([0, 0, prim.yaw_rad])
        body = pb.createMultiBody(0.0, shape, -1, list(prim.center), orn, physicsClientId=c)
        radius = 0.5 * math.hypot(prim.size[0], prim.size[1])
        self._bodies.append((body, np.array(prim.center[:2]), radius))
        self._body_arrays = None
        return body

    def _reset_state(self, pose: Pose2D) -> None:
        self._pose = pose
        self._v = 0.0
        self._w = 0.0
        self._cmd = (0.0, 0.0)
        self._place(pose)

    def _place(self, pose: Pose2D) -> None:
        pb.resetBasePositionAndOrientation(
            self._robot,
            [pose.x, pose.y, self.spec.height_m / 2 + 0.005],
            pb.getQuaternionFromEuler([0, 0, pose.yaw]),
            physicsClientId=self._client,
        )

    def _contacts(self, pose: Pose2D) -> dict[int, float]:
        """Signed distance (m, < 0 = penetration) to each body within ``CONTACT_RELEASE_M``."""
        r = self.spec.footprint_radius_m
        p = np.array([pose.x, pose.y])
        if self._body_arrays is None:
            ids = np.array([b for b, _, _ in self._bodies], np.int64)
            centres = np.array([c for _, c, _ in self._bodies], np.float64).reshape(-1, 2)
            reach = np.array([rad for _, _, rad in self._bodies], np.float64)
            self._body_arrays = (ids, centres, reach)
        ids, centres, reach = self._body_arrays
        d2 = ((centres - p) ** 2).sum(axis=1)
        near = ids[d2 < (reach + r + 0.05) ** 2].tolist()
        if not near:
            return {}
        self._place(pose)
        out = {}
        for body in near:
            pts = pb.getClosestPoints(
                self._robot, body, CONTACT_RELEASE_M, physicsClientId=self._client
            )
            if pts:
                out[body] = min(pt[8] for pt in pts)
        return out

    @staticmethod
    def _hits(dist: dict[int, float]) -> set[int]:
        return {b for b, d in dist.items() if d < -1e-4}

    def _prim_name(self, prim: Primitive) -> str:
        """A static body's name for a ``CollisionEvent``: the world file's column id or clutter
        index, else what the scenery around the bridge holds of its kind (embankment walls and
        buildings are boxes, trees cylinders)."""
        x, y = prim.center[0], prim.center[1]

        def at(ox: float, oy: float) -> bool:
            return abs(ox - x) < 1e-6 and abs(oy - y) < 1e-6

        if prim.label == Label.COLUMN:
            for col in self.world.columns:
                if at(col.x, col.y):
                    return f"column {col.id}"
        for i, cl in enumerate(self.world.clutter):
            if cl.type == prim.kind and at(cl.x, cl.y):
                return f"clutter {i} ({cl.type}, {LABEL_NAMES[cl.label]})"
        if prim.kind == "cylinder":
            return "tree"
        d = self.world.deck
        if prim.size[2] == d.soffit + d.thickness:  # the embankments carry the deck
            return "wall"
        return "building"

    def _record_onset(self, body: int, tried: Pose2D, stopped: Pose2D, depth: float) -> None:
        """Record a contact onset with ``body``: the move to ``tried`` was blocked, the robot
        stands at ``stopped``."""
        self._place(tried)
        pts = pb.getClosestPoints(
            self._robot, body, CONTACT_RELEASE_M, physicsClientId=self._client
        )
        on_b = min(pts, key=lambda pt: pt[8])[6] if pts else (tried.x, tried.y)
        self._events.append(
            CollisionEvent(
                t_s=round(self._n_sub * self._sub_dt, 6),
                body=self._body_names.get(body, f"body {body}"),
                pose=stopped,
                cmd=self._cmd,
                velocity=(self._v, self._w),
                contact_xy=(float(on_b[0]), float(on_b[1])),
                depth_m=-depth,
            )
        )

    # ----------------------------------------------------------------------------------------
    # Robot port

    def now(self) -> float:
        return self._clock

    def drive(self, v_mps: float, w_radps: float) -> None:
        """Command (m/s, rad/s), clipped to the robot's limits. A non-finite command (nan, inf:
        a bad port value or a planner's division by zero) stops the robot, as the ROS 2 driver
        does with nan, instead of entering the integration and turning the pose into nan."""
        s = self.spec
        v, w = float(v_mps), float(w_radps)
        if not (math.isfinite(v) and math.isfinite(w)):
            v, w = 0.0, 0.0
        self._cmd = (
            float(np.clip(v, -s.max_linear_mps, s.max_linear_mps)),
            float(np.clip(w, -s.max_angular_radps, s.max_angular_radps)),
        )

    def step(self, dt_s: float) -> None:
        if dt_s < 0:
            raise ValueError(f"step: dt_s must be >= 0, got {dt_s}")
        self._clock += dt_s
        while self._n_sub * self._sub_dt < self._clock - 1e-9:
            self._substep()

    def _substep(self) -> None:
        s, dt, noise = self.spec, self._sub_dt, self.options.odometry
        self._tilt_rate = 0.0
        if s.tilt_head is not None and self._tilt != self._tilt_cmd:
            d = s.tilt_head.max_speed_radps * dt
            step = min(max(self._tilt_cmd - self._tilt, -d), d)
            self._tilt += step
            self._tilt_rate = step / dt
        if s.lift is not None and self._lift != self._lift_cmd:
            d = s.lift.max_speed_mps * dt
            self._lift += min(max(self._lift_cmd - self._lift, -d), d)
        cv, cw = self._cmd
        dv = s.max_linear_accel_mps2 * dt
        dw = s.max_angular_accel_radps2 * dt
        self._v += min(max(cv - self._v, -dv), dv)
        self._w += min(max(cw - self._w, -dw), dw)
        self._n_sub += 1
        if self._n_sub % int(self.options.physics_hz) == 0 and noise.slip_sigma > 0:
            self._slip = max(0.0, self._rng_odom.normal(noise.slip, noise.slip_sigma))
        # wheel travel this sub-step (metres at the rim)
        half = s.wheel_separation_m / 2
        dl = (self._v - self._w * half) * dt
        dr = (self._v + self._w * half) * dt
        if dl != 0.0 or dr != 0.0:
            keep = 1.0 - self._slip
            p = self._pose
            nx, ny, nyaw = _integrate(
                p.x, p.y, p.yaw, keep * (dl + dr) / 2, keep * (dr - dl) / (2 * half)
            )
            new = Pose2D(nx, ny, nyaw)
            dist = self._contacts(new)
            hits = self._hits(dist)
            if hits:
                turned = Pose2D(p.x, p.y, nyaw)
                new = turned if not self._hits(self._contacts(turned)) else p
            # a contact's onset counts once; it ends when the robot is CONTACT_RELEASE_M away
            onsets = hits - self._touching
            self._collisions += len(onsets)
            for body in sorted(onsets):
                self._record_onset(body, Pose2D(nx, ny, nyaw), new, dist[body])
            self._touching = (self._touching & set(dist)) | hits
            self._pose = new
            # odometry: what the encoders say, with the wheel-radius belief errors and noise
            if noise.encoder_sigma > 0:
                el, er = self._rng_odom.normal(0.0, noise.encoder_sigma, 2)
            else:
                el = er = 0.0
            ml = dl * self._radius_err[0] * (1 + el)
            mr = dr * self._radius_err[1] * (1 + er)
            turn = (mr - ml) / (2 * half)
            if noise.heading == "imu":
                turn = self._gyro(wrap_angle(new.yaw - p.yaw), dt)
            ox, oy, oyaw = self._odom
            self._odom = _integrate(ox, oy, oyaw, (ml + mr) / 2, turn)
            self._odom_vel = ((ml + mr) / 2 / dt, turn / dt)
        else:
            self._odom_vel = (0.0, 0.0)
            if noise.heading == "imu":  # standing still, the gyro's heading still wanders
                ox, oy, oyaw = self._odom
                self._odom = (ox, oy, oyaw + self._gyro(0.0, dt))
        self._latch_frame()

    def _gyro(self, true_turn: float, dt: float) -> float:
        """The IMU's turn over a sub-step of ``dt`` seconds in which the robot turned
        ``true_turn``: scaled, biased and noisy as the MEMS gyro's integral is."""
        noise = self.options.odometry
        white = 0.0
        if noise.gyro_noise_radps_rthz > 0:
            white = noise.gyro_noise_radps_rthz * math.sqrt(dt) * self._rng_gyro.standard_normal()
        return true_turn * self._gyro_scale + self._gyro_bias * dt + white

    def _latch_frame(self) -> None:
        t = self._n_sub * self._sub_dt
        due = self._next_frame / self.rate_hz
        if t >= due - 1e-9:
            motion = self._camera_motion(self._v, self._w, self._tilt_rate, self._tilt)
            self._pending = (round(due, 9), self._pose, self._tilt, motion)
            self._next_frame = int(math.floor(t * self.rate_hz + 1e-6)) + 1

    def get_frame(self) -> RgbdFrame | None:
        if self._pending is None:
            return None
        t, pose, tilt, motion = self._pending
        self._pending = None
        self._last_frame_pose = pose
        self._last_frame_tilt = tilt
        rgb, depth, labels = self.render(pose, tilt, motion=motion, t_s=t)
        return RgbdFrame(t, rgb, depth, self.intrinsics, labels)

    def _camera_motion(
        self, v: float, w: float, tilt_rate: float, tilt: float, inspection: bool = False
    ) -> CameraMotion:
        """The perception (or, ``inspection``, the inspection) camera's twist in its optical
        frame for the base moving at (v m/s, w rad/s) and the tilt head turning at
        ``tilt_rate`` rad/s (about the optical centre; a camera the head does not carry does
        not turn with it)."""
        if not (inspection or self.spec.tilt_head is None or self.spec.perception_on_head):
            tilt_rate = 0.0
        if v == 0.0 and w == 0.0 and tilt_rate == 0.0:
            return CameraMotion()
        T = self.T_base_inspection_at(tilt) if inspection else self.T_base_cam_at(tilt)
        R, p = T[:3, :3], T[:3, 3]
        omega_b = np.array([0.0, -tilt_rate, w])  # pitching up turns about the base's -y
        vel_b = np.array([v - w * p[1], w * p[0], 0.0])
        om, vl = R.T @ omega_b, R.T @ vel_b
        return CameraMotion(
            (float(vl[0]), float(vl[1]), float(vl[2])), (float(om[0]), float(om[1]), float(om[2]))
        )

    @property
    def _renderer(self) -> RaycastRenderer | None:
        """The perception frames' renderer (None before the first frame)."""
        return self._renderers.get(FRAMES)

    def _renderer_for(self, stream: str, K: CameraIntrinsics) -> RaycastRenderer:
        """``stream``'s renderer at intrinsics ``K``: built on first use, rebuilt when the scene
        changed since it last rendered."""
        r = self._renderers.get(stream)
        if r is None:
            r = self._renderers[stream] = self._make_renderer(K)
        elif stream in self._stale:
            r.rebuild(self._full_mesh())
        self._stale.discard(stream)
        return r

    def _make_renderer(self, K: CameraIntrinsics) -> RaycastRenderer:
        return RaycastRenderer(
            self._full_mesh(),
            self._atlas,
            K,
            threads=self.options.render_threads,
            ground_samples=self.options.ground_samples,
            slant_samples=self.options.slant_samples,
        )

    def render(
        self,
        pose_world: Pose2D,
        tilt_rad: float = 0.0,
        motion: CameraMotion | None = None,
        t_s: float | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """RGB, depth (m) and labels of the perception camera from a base pose in the world with
        the tilt head at ``tilt_rad``, through the realistic sensor when it is on (the camera
        moving with ``motion``, default still, at time ``t_s``, default now) and the noise
        model."""
        renderer = self._renderer_for(FRAMES, self.intrinsics)
        T = pose_world.T() @ self.T_base_cam_at(tilt_rad)
        rgb, depth, labels = renderer.render(T)
        if self._sensor is not None:
            K = self.intrinsics
            cos = renderer.cos_view.reshape(K.height, K.width)
            rgb, depth, labels = self._sensor.apply(
                rgb,
                depth,
                labels,
                self._clock if t_s is None else t_s,
                motion or CameraMotion(),
                cos,
            )
        return self._noisy(rgb, depth, labels)

    def _noisy(
        self, rgb: np.ndarray, depth: np.ndarray, labels: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The camera noise model applied to a rendered image."""
        o = self.options
        if o.depth_noise_per_m2 > 0:
            noise = self._rng_cam.standard_normal(depth.shape, dtype=np.float32)
            depth = np.where(depth > 0, depth + noise * o.depth_noise_per_m2 * depth**2, 0.0)
            depth = depth.astype(np.float32)
        if o.rgb_noise_sigma > 0:
            n = self._rng_cam.normal(0.0, o.rgb_noise_sigma, rgb.shape)
            rgb = np.clip(rgb + n, 0, 255).astype(np.uint8)
        return rgb, depth, labels

    # --- tilt head and inspection stream -------------------------------------------------------
    def tilt_rad(self) -> float:
        """The tilt head's angle (its encoder reads the true angle); 0 without a head."""
        return float(self._tilt)

    def _command_tilt(self, tilt_rad: float) -> None:
        self._tilt_cmd = float(tilt_rad)

    def lift_m(self) -> float:
        """The camera lift's position (its encoder reads the true one); 0 without a lift."""
        return float(self._lift)

    def _command_lift(self, lift_m: float) -> None:
        self._lift_cmd = float(lift_m)

    def capture_image(self) -> tuple[np.ndarray, CameraIntrinsics]:
        """One image of the inspection camera from its pose now (on the mast and the tilt head
        where there are), a single ray cast at its full resolution (its own renderer, built on
        first use, so the perception frames keep their size)."""
        K = self.spec.inspection_camera.intrinsics()
        T = self._pose.T() @ self.T_base_inspection_at(self._tilt)
        rgb, _, _ = self._renderer_for(CAPTURE, K).render(T)
        if self.options.sensor_realism:
            # the colour part of the sensor (the inspection stream is the same colour sensor;
            # no lens model: its images are recorded with pinhole intrinsics)
            if self._capture_sensor is None:
                self._capture_sensor = SensorModel(
                    self.options.sensor, K, self.seed + 7919, buffered=False
                )
            motion = self._camera_motion(self._v, self._w, self._tilt_rate, self._tilt, True)
            rgb, _ = self._capture_sensor.geometric(rgb, None, motion, 2.0)
            rgb = self._capture_sensor.apply_colour(rgb, self._clock, K)
        rgb, _, _ = self._noisy(rgb, np.zeros(rgb.shape[:2], np.float32), rgb[..., 0])
        self._last_capture_T = T
        return rgb, K

    def capture_intrinsics(self) -> CameraIntrinsics:
        return self.spec.inspection_camera.intrinsics()

    def capture_depth(self) -> tuple[np.ndarray, CameraIntrinsics]:
        """Depth (m) the inspection camera's depth stream sees now, aligned to its colour
        image's optical frame at ``INSPECTION_DEPTH_WIDTH`` pixels across (a D435's depth is
        coarser than its colour; what it is used for, a face's height, needs no more): a ray
        cast from the inspection camera's pose (on the mast and the tilt head where there are)
        through the realistic sensor's depth model when it is on, else the noise model's."""
        K = self.spec.inspection_camera.intrinsics()
        w = min(K.width, INSPECTION_DEPTH_WIDTH)
        K = K.scaled(w, max(1, round(K.height * w / K.width)))
        renderer = self._renderer_for(CAPTURE_DEPTH, K)
        T = self._pose.T() @ self.T_base_inspection_at(self._tilt)
        rgb, depth, _ = renderer.render(T)
        if self.options.sensor_realism:
            if self._depth_sensor is None:
                self._depth_sensor = SensorModel(
                    self.options.sensor, K, self.seed + 7927, buffered=False
                )
            cos = renderer.cos_view.reshape(K.height, K.width)
            depth = self._depth_sensor.depth(depth, rgb, cos)
        elif self.options.depth_noise_per_m2 > 0:
            n = self._rng_depth.standard_normal(depth.shape, dtype=np.float32)
            sigma = self.options.depth_noise_per_m2 * depth**2
            depth = np.where(depth > 0, depth + n * sigma, 0.0).astype(np.float32)
        return depth, K

    def last_capture_T_world_cam(self) -> np.ndarray | None:
        """Ground-truth camera pose (4x4, world) of the last ``capture_image()`` (None before)."""
        return None if self._last_capture_T is None else self._last_capture_T.copy()

    def last_frame_tilt_rad(self) -> float:
        """Tilt head angle at which the frame ``get_frame()`` returned last was taken."""
        return float(self._last_frame_tilt)

    def get_odometry(self) -> Odometry:
        x, y, yaw = self._odom
        v, w = self._odom_vel
        return Odometry(self._clock, Pose2D(float(x), float(y), float(yaw)), float(v), float(w))

    def collisions(self) -> int:
        return self._collisions

    def collision_events(self, since: int = 0) -> list[CollisionEvent]:
        """The contact onsets so far, oldest first, from the ``since``-th on (one per
        ``collisions()``)."""
        return self._events[since:]

    def ground_truth_pose(self) -> Pose2D:
        return self._pose

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            for r in self._renderers.values():
                r.close()
            pb.disconnect(physicsClientId=self._client)

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass

    # ----------------------------------------------------------------------------------------
    # simulator extras

    @property
    def camera_readout_s(self) -> float:
        """The realistic sensor's rolling-shutter readout; 0 for the clean render."""
        return float(self._sensor.p.rolling_shutter_s) if self._sensor is not None else 0.0

    @property
    def start_pose_world(self) -> Pose2D:
        return self._start

    @property
    def velocity(self) -> tuple[float, float]:
        """True (v, w) after acceleration limits (before slip)."""
        return self._v, self._w

    def T_world_cam(self) -> np.ndarray:
        """4x4 ground-truth pose of the perception camera's optical frame in the world (at the
        head's tilt where the head carries it)."""
        return self._pose.T() @ self.T_base_cam_at(self._tilt)

    def last_frame_T_world_cam(self) -> np.ndarray:
        """Ground-truth camera pose (4x4, world) of the frame ``get_frame()`` returned last."""
        return self._last_frame_pose.T() @ self.T_base_cam_at(self._last_frame_tilt)

    def teleport(self, pose_world: Pose2D) -> None:
        """Move the robot instantly (fault injection: kidnapping); odometry does not notice."""
        self._reset_state(pose_world)
        self._touching = set()

    def add_obstacle(
        self,
        kind: str,
        x: float,
        y: float,
        size: tuple[float, float, float],
        yaw_rad: float = 0.0,
        label: int = 1,
    ) -> int:
        """Add a box (size = extents) or cylinder (size = 2r, 2r, height) on the floor; its id."""
        if kind not in ("box", "cylinder"):
            raise ValueError(f"add_obstacle: kind must be box or cylinder, got {kind!r}")
        cl = Clutter(
            kind, x, y, (float(size[0]), float(size[1]), float(size[2])), yaw_rad, int(label)
        )
        body = self._add_body(self._clutter_prim(cl))
        oid = self._next_obstacle
        self._next_obstacle += 1
        self._body_names[body] = f"obstacle {oid}"
        self._obstacles[oid] = (cl, body)
        self._obstacle_mesh[oid] = (cl, self._bake_obstacle(cl))
        self._stale = set(self._renderers)
        return oid

    def move_obstacle(
        self, obstacle_id: int, x: float, y: float, yaw_rad: float | None = None
    ) -> None:
        """Move an obstacle added with ``add_obstacle``."""
        if obstacle_id not in self._obstacles:
            raise ValueError(f"move_obstacle: unknown obstacle id {obstacle_id}")
        cl, body = self._obstacles[obstacle_id]
        cl = replace(cl, x=x, y=y, yaw_rad=cl.yaw_rad if yaw_rad is None else yaw_rad)
        prim = self._clutter_prim(cl)
        pb.resetBasePositionAndOrientation(
            body,
            list(prim.center),
            pb.getQuaternionFromEuler([0, 0, cl.yaw_rad]),
            physicsClientId=self._client,
        )
        self._bodies = [(b, np.array([x, y]) if b == body else c, r) for b, c, r in self._bodies]
        self._body_arrays = None
        self._obstacles[obstacle_id] = (cl, body)
        self._stale = set(self._renderers)

    def remove_obstacle(self, obstacle_id: int) -> None:
        if obstacle_id not in self._obstacles:
            raise ValueError(f"remove_obstacle: unknown obstacle id {obstacle_id}")
        cl, body = self._obstacles.pop(obstacle_id)
        self._obstacle_mesh.pop(obstacle_id)
        pb.removeBody(body, physicsClientId=self._client)
        self._bodies = [t for t in self._bodies if t[0] != body]
        self._body_arrays = None
        self._stale = set(self._renderers)

    @staticmethod
    def _clutter_prim(cl: Clutter) -> Primitive:
        return Primitive(cl.type, (cl.x, cl.y, cl.size[2] / 2), cl.size, cl.yaw_rad, cl.label)

    def _bake_obstacle(self, cl: Clutter) -> SceneMesh:
        b = _Builder(np.random.default_rng([self.world.seed, 11, self._next_obstacle]))
        add_clutter(b, cl)
        mesh = b.finish()
        base = self._base_mesh
        occluders = SceneMesh(
            np.vstack([base.vertices, mesh.vertices]),
            np.vstack([base.triangles, mesh.triangles + len(base.vertices)]),
        )
        bake_lighting(mesh, occluders=occluders)
        return mesh

    @staticmethod
    def _moved(mesh: SceneMesh, c0: Clutter, c1: Clutter) -> SceneMesh:
        """An obstacle's mesh carried rigidly from pose c0 to pose c1 (texture stays put on it)."""
        if (c0.x, c0.y, c0.yaw_rad) == (c1.x, c1.y, c1.yaw_rad):
            return mesh
        dyaw = c1.yaw_rad - c0.yaw_rad
        c, s = math.cos(dyaw), math.sin(dyaw)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        p0 = np.array([c0.x, c0.y, 0.0])
        p1 = np.array([c1.x, c1.y, 0.0])
        v = (mesh.vertices.astype(np.float64) - p0) @ R.T + p1
        uv = mesh.uv_axes.astype(np.float64).copy()
        for k in (0, 4):
            U = uv[:, k : k + 3]
            U2 = U @ R.T
            uv[:, k + 3] += U @ p0 - U2 @ p1
            uv[:, k : k + 3] = U2
        return replace(mesh, vertices=v.astype(np.float32), uv_axes=uv.astype(np.float32))

    def _full_mesh(self) -> SceneMesh:
        if not self._obstacles:
            return self._base_mesh
        base = self._base_mesh
        parts = [base]
        for oid, (cl, _) in self._obstacles.items():
            c0, mesh0 = self._obstacle_mesh[oid]
            parts.append(self._moved(mesh0, c0, cl))
        offsets = np.cumsum([0] + [len(m.vertices) for m in parts[:-1]])
        return SceneMesh(
            np.vstack([m.vertices for m in parts]),
            np.vstack([m.triangles + o for m, o in zip(parts, offsets)]),
            np.concatenate([m.labels for m in parts]),
            np.concatenate([m.materials for m in parts]),
            np.vstack([m.uv_axes for m in parts]),
            np.vstack([m.corner_light for m in parts]),
            base.primitives,
            np.concatenate([m.ground for m in parts]),
            base.ground_light,
        )

    def scene_mesh(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vertices (V,3), triangles (T,3) and per-triangle labels (T,) of the scene, obstacles included."""
        m = self._full_mesh()
        return m.vertices.astype(np.float64), m.triangles.astype(np.int64), m.labels.copy()
