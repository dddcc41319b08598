"""Test kit: a kinematic ``FakeRobot``, scripted SLAM / segmentation, a fake parametric map,
navigator and costmap, and ``tick_until``. Our own tests use it, and so can anyone testing a
behaviour of their own (docs/testing.md)::

    from behaviors.testing import FakeColumn, build, make_world, tick_until
    world = make_world(columns=[FakeColumn(0, (3.0, 0.0))])
    node = build(MyBehaviour)          # set up with the world's services
    ticks = tick_until(node, lambda: node.status == Status.SUCCESS, max_ticks=50)
    assert world.faces.done == {(0, 1)}

Every fake satisfies the Protocol of the service it stands in for (``perception.slam.api``,
``mapping.api``, ``navigation.api``, ``behaviors.services``); mypy checks it (see the end of
this file).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import py_trees
from py_trees.common import Status
from py_trees.ports import CONST_PREFIX, DOT_REPLACEMENT

from behaviors.base import MissionBehaviour, setup_tree
from behaviors.perception import as_tracking_state
from behaviors.services import CaptureSink, MissionServices
from behaviors.world_model import MissionParams, Target, World, wrap_angle
from core.camera import CameraIntrinsics, RgbdFrame
from core.labels import Label
from mapping.api import ColumnMap, Costmap
from mapping.costmap import PointMemory
from mapping.goals import FaceGoal
from navigation.api import (
    BackOutRequest,
    BackUpRequest,
    GoalNavigator,
    NavPhase,
    RecoveryFactory,
    RecoveryMotion,
    RecoveryRequest,
    SpinRequest,
    WaitRequest,
)
from navigation.errors import NavError, NavState, as_error
from navigation.footprint import Footprint
from navigation.limits import KinematicLimits
from navigation.recovery import BackOut as BackOutMotion
from perception.segmentation.segmenter import FrameSegmenter
from perception.slam.api import SlamSystem
from perception.slam.types import TrackingState
from robots.port import Odometry, Pose2D, Robot
from robots.spec import TurtleBot3Spec


# --- robot --------------------------------------------------------------------------------------
class FakeRobot(Robot):
    """Unicycle on a perfect clock. Frames come from ``frame_fn(robot)`` (default: a textured
    plane ``wall_depth_m`` ahead, all column pixels, its texture shifted sideways by the yaw);
    odometry is the true pose plus an optional drift per metre. Circular ``obstacles``
    [(x, y, r)] count collisions. With a ``spec`` that has a tilt head, the head moves towards
    its command at the head's speed limit; ``capture_size`` (width, height) gives it an
    inspection stream: the frame's texture scaled to that size (60 deg wide), shifted by the
    tilt as by the yaw, so every view is an image of its own."""

    def __init__(
        self,
        pose: Pose2D | None = None,
        size: tuple[int, int] = (64, 48),
        frame_fn: Callable[[FakeRobot], RgbdFrame | None] | None = None,
        wall_depth_m: float = 0.96,
        obstacles: Sequence[tuple[float, float, float]] = (),
        spec: TurtleBot3Spec | None = None,
        capture_size: tuple[int, int] | None = None,
    ) -> None:
        self.spec = spec or TurtleBot3Spec.burger()
        self.capture_size = capture_size
        self.captures = 0
        self.intrinsics = CameraIntrinsics.from_hfov(size[0], size[1], math.radians(60))
        self.true_pose = pose or Pose2D(0.0, 0.0, 0.0)
        self.t = 0.0
        self.cmd = (0.0, 0.0)
        self.frame_fn = frame_fn
        self.wall_depth_m = wall_depth_m
        self.obstacles = list(obstacles)
        self.n_collisions = 0
        self._colliding = False
        self.drive_log: list[tuple[float, float, float]] = []
        self.closed = False
        self._rng = np.random.default_rng(0)
        self._texture = self._rng.integers(0, 255, (size[1], size[0], 3), dtype=np.uint8)
        self.tilt = 0.0
        self.tilt_cmd = 0.0
        self.lift = 0.0
        self.lift_cmd = 0.0

    def now(self) -> float:
        return self.t

    def step(self, dt_s: float) -> None:
        v, w = self.cmd
        p = self.true_pose
        yaw = p.yaw + 0.5 * w * dt_s
        nx, ny = p.x + v * dt_s * math.cos(yaw), p.y + v * dt_s * math.sin(yaw)
        hit = any(
            math.hypot(nx - ox, ny - oy) < r + self.spec.footprint_radius_m
            for ox, oy, r in self.obstacles
        )
        if hit:
            if not self._colliding:
                self.n_collisions += 1
            self._colliding = True
            nx, ny = p.x, p.y
        else:
            self._colliding = False
        self.true_pose = Pose2D(nx, ny, wrap_angle(p.yaw + w * dt_s))
        head = self.spec.tilt_head
        if head is not None:
            d = head.max_speed_radps * dt_s
            self.tilt += min(max(self.tilt_cmd - self.tilt, -d), d)
        lift = self.spec.lift
        if lift is not None:
            d = lift.max_speed_mps * dt_s
            self.lift += min(max(self.lift_cmd - self.lift, -d), d)
        self.t += dt_s

    def tilt_rad(self) -> float:
        return self.tilt

    def capture_intrinsics(self) -> CameraIntrinsics:
        if self.capture_size is None:
            return self.intrinsics
        return CameraIntrinsics.from_hfov(*self.capture_size, math.radians(60))

    def capture_image(self) -> tuple[np.ndarray, CameraIntrinsics] | None:
        if self.capture_size is None:
            return None
        import cv2

        K = self.capture_intrinsics()
        self.captures += 1
        shift = int(round(self.true_pose.yaw * self.intrinsics.fx))
        rgb = np.roll(self._texture, (int(round(self.tilt * self.intrinsics.fy)), -shift), (0, 1))
        return cv2.resize(rgb, (K.width, K.height), interpolation=cv2.INTER_NEAREST), K

    def _command_tilt(self, tilt_rad: float) -> None:
        self.tilt_cmd = tilt_rad

    def lift_m(self) -> float:
        return self.lift

    def _command_lift(self, lift_m: float) -> None:
        self.lift_cmd = lift_m

    def get_frame(self) -> RgbdFrame | None:
        if self.frame_fn is not None:
            return self.frame_fn(self)
        K = self.intrinsics
        depth = np.full((K.height, K.width), self.wall_depth_m, dtype=np.float32)
        labels = np.full((K.height, K.width), int(Label.COLUMN), dtype=np.uint8)
        shift = int(round(self.true_pose.yaw * K.fx))  # turning moves the texture sideways
        rgb = np.roll(self._texture, -shift, axis=1) if shift else self._texture
        return RgbdFrame(self.t, rgb, depth, K, labels)

    def get_odometry(self) -> Odometry:
        return Odometry(self.t, self.true_pose, self.cmd[0], self.cmd[1])

    def drive(self, v_mps: float, w_radps: float) -> None:
        v = float(np.clip(v_mps, -self.spec.max_linear_mps, self.spec.max_linear_mps))
        w = float(np.clip(w_radps, -self.spec.max_angular_radps, self.spec.max_angular_radps))
        self.cmd = (v, w)
        self.drive_log.append((self.t, v, w))

    def close(self) -> None:
        self.stop()
        self.closed = True

    def collisions(self) -> int:
        return self.n_collisions

    def ground_truth_pose(self) -> Pose2D | None:
        return self.true_pose


# --- perception ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class FakeTrack:
    """Shape of ``perception.slam.TrackResult``."""

    t: float
    state: TrackingState
    T_map_cam: np.ndarray | None
    point_ids: np.ndarray
    pixels: np.ndarray
    xyz: np.ndarray
    is_keyframe: bool = False
    n_inliers: int = 0
    map_corrected: bool = False
    correction: str = ""
    """``"loop"`` or ``"compass"`` when ``map_corrected``."""
    keyframe: int = -1
    keyframe_corrections: dict[int, np.ndarray] | None = None


StateScript = Sequence[TrackingState | str] | Callable[[int], TrackingState | str]
"""Tracking states per SLAM call: a list (consumed in order, the last one repeating) or
``f(call_index)``; a state may be written by name (``"OK"``, ``"LOST"``)."""


class ScriptedSlam:
    """SLAM whose pose is the odometry pose it is given; ``states`` scripts the tracking state
    per call (``StateScript``). While LOST it returns no pose, like the real SLAM."""

    def __init__(self, robot: Robot, states: StateScript = (TrackingState.OK,)) -> None:
        self.robot = robot
        self.states = states
        self.calls = 0

    def track(self, frame: RgbdFrame, odom: Pose2D | None = None) -> FakeTrack:
        i = self.calls
        self.calls += 1
        if callable(self.states):
            state = as_tracking_state(self.states(i))
        else:
            state = as_tracking_state(self.states[min(i, len(self.states) - 1)])
        pose = odom or Pose2D(0.0, 0.0, 0.0)
        T = pose.T() @ self.robot.T_base_cam if state is TrackingState.OK else None
        # one map point straight ahead, so the mapper is fed once per frame
        K = frame.intrinsics
        uv = np.array([[K.cx, K.cy]], dtype=np.float32)
        xyz = (pose.T() @ np.array([1.0, 0.0, 0.2, 1.0]))[:3][None]
        return FakeTrack(frame.t, state, T, np.array([0], dtype=np.int64), uv, xyz)

    def map_points(self) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros((0,), dtype=np.int64), np.zeros((0, 3))

    def pop_culled_ids(self) -> np.ndarray:
        return np.zeros((0,), dtype=np.int64)

    def trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(0), np.zeros((0, 4, 4))

    def close(self) -> None:
        pass


class FakeSegmenter:
    """Returns ``frame.gt_labels`` when present, else all ``label``."""

    def __init__(self, label: int = int(Label.COLUMN)) -> None:
        self.label = label

    def segment(self, frame: RgbdFrame) -> np.ndarray:
        if frame.gt_labels is not None:
            return frame.gt_labels
        return np.full(frame.depth_m.shape, self.label, dtype=np.uint8)


# --- parametric map -----------------------------------------------------------------------------
@dataclass(frozen=True)
class FakeBox:
    center_xy: np.ndarray
    size: np.ndarray
    yaw_rad: float = 0.0
    z_min: float = 0.0
    z_max: float = 4.0
    observed: tuple[bool, bool] = (True, True)


@dataclass
class FakeColumn:
    """A column the fake map knows; ``found_after_tick`` hides it until the mapper has been
    updated that many times (a column found while driving)."""

    id: int
    center_xy: tuple[float, float]
    size: tuple[float, float] = (1.0, 1.0)
    yaw_rad: float = 0.0
    n_points: int = 100
    found_after_tick: int = 0
    invalid_faces: frozenset[int] = frozenset()
    faces_done: set[int] = field(default_factory=set)
    observed: tuple[bool, bool] = (True, True)
    """Which extents are measured (False: filled square, as ``mapping.boxes.Box.observed``)."""

    @property
    def box(self) -> FakeBox:
        return FakeBox(
            np.asarray(self.center_xy, dtype=float),
            np.asarray(self.size, dtype=float),
            self.yaw_rad,
            observed=self.observed,
        )


def box_face_goals(
    column_id: int, box: Any, standoff_m: float, invalid: Iterable[int] = ()
) -> list[FaceGoal]:
    """Face goals of a box as DESIGN.md defines them: face centre (0 +x, 1 +y, 2 -x, 3 -y of the
    box axes) pushed out along the normal by ``standoff_m``, yaw facing the face."""
    c, s = math.cos(box.yaw_rad), math.sin(box.yaw_rad)
    ax, ay = np.array([c, s]), np.array([-s, c])
    half = np.asarray(box.size, dtype=float) / 2.0
    normals = [ax, ay, -ax, -ay]
    halves = [half[0], half[1], half[0], half[1]]
    goals = []
    bad = set(invalid)
    for face, (n, hlen) in enumerate(zip(normals, halves)):
        centre = np.asarray(box.center_xy, dtype=float) + n * hlen
        g = centre + n * standoff_m
        yaw = math.atan2(-n[1], -n[0])
        goals.append(
            FaceGoal(column_id, face, float(g[0]), float(g[1]), yaw, centre, n, face not in bad)
        )
    return goals


class FakeMapper:
    """The ``mapping.ColumnMapper`` facade over a scripted list of columns."""

    def __init__(self, columns: Sequence[FakeColumn] = ()) -> None:
        self._columns = list(columns)
        self.updates = 0

    def update(
        self,
        observed_ids: Any,
        observed_labels: Any,
        map_ids: Any,
        map_xyz: Any,
        culled_ids: Any = None,
        viewpoint_xy: Any = None,
    ) -> bool:
        before = len(self.columns())
        self.updates += 1
        return len(self.columns()) != before

    def flush(self) -> bool:
        return False

    def columns(self) -> list[FakeColumn]:
        return [c for c in self._columns if self.updates >= c.found_after_tick]

    def column_point_xyz(self) -> np.ndarray:
        return np.zeros((0, 3))

    def mark_face_done(self, column_id: int, face: int) -> None:
        for c in self._columns:
            if c.id == column_id:
                c.faces_done.add(int(face))
                return
        raise KeyError(f"no column {column_id} in the map")  # as mapping.ColumnMapper does

    def unmark_face_done(self, column_id: int, face: int) -> None:
        for c in self._columns:
            if c.id == column_id:
                c.faces_done.discard(int(face))
                return
        raise KeyError(f"no column {column_id} in the map")

    def face_goals(self, column_id: int, standoff_m: float, occupied: Any = None) -> list[FaceGoal]:
        for c in self._columns:
            if c.id == column_id:
                return box_face_goals(c.id, c.box, standoff_m, c.invalid_faces)
        return []

    def move_column(self, column_id: int, dx: float, dy: float) -> None:
        for c in self._columns:
            if c.id == column_id:
                c.center_xy = (c.center_xy[0] + dx, c.center_xy[1] + dy)

    def to_json(self) -> dict:
        return {
            "columns": [
                {
                    "id": c.id,
                    "center_xy": list(c.center_xy),
                    "size": list(c.size),
                    "yaw_rad": c.yaw_rad,
                    "n_points": c.n_points,
                    "faces_done": sorted(c.faces_done),
                }
                for c in self.columns()
            ]
        }


# --- navigation ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class FakeNavStatus:
    """Shape of ``navigation.NavStatus``."""

    state: NavState
    error: NavError
    v: float
    w: float
    path: Any = None
    phase: NavPhase = NavPhase.NONE

    @property
    def reason(self) -> str:
        return self.error.value if self.state is NavState.FAILED else self.phase.value


class FakeNavigator:
    """Turn-then-drive controller with the ``navigation.Navigator`` interface. ``fail_first``
    makes the first n goals fail with ``reason`` (a ``NavError``, or its name) after
    ``fail_after_s``; ``fail_when(goal) -> NavError | None`` fails every goal it names (a goal
    inside an obstacle: all goals within 5 cm of one pose, say), after the same delay."""

    def __init__(
        self,
        max_v: float = 0.2,
        max_w: float = 1.0,
        fail_first: int = 0,
        reason: NavError | str = NavError.PROGRESS_TIMEOUT,
        fail_after_s: float = 1.0,
        fail_when: Callable[[tuple[float, float, float]], NavError | None] | None = None,
    ) -> None:
        self.max_v, self.max_w = max_v, max_w
        self.fail_left = fail_first
        self.reason = as_error(reason)
        self.fail_after_s = fail_after_s
        self.fail_when = fail_when
        self.goal: tuple[float, float, float] | None = None
        self.goals_set: list[tuple[float, float, float]] = []
        self.t0: float | None = None
        self.cancelled = 0
        self._was_cancelled = False

    def set_goal(
        self, goal: tuple[float, float, float], xy_tol_m: float, yaw_tol_rad: float
    ) -> None:
        self.goal = tuple(float(v) for v in goal)  # type: ignore[assignment]
        self.xy_tol, self.yaw_tol = xy_tol_m, yaw_tol_rad
        self.goals_set.append(self.goal)  # type: ignore[arg-type]
        self.t0 = None
        self._was_cancelled = False

    def cancel(self) -> None:
        self.cancelled += 1
        self._was_cancelled = self.goal is not None
        self.goal = None

    def update(
        self, t: float, pose: tuple[float, float, float], vel: tuple[float, float], grid: Any
    ) -> FakeNavStatus:
        if self.goal is None:
            why = NavError.CANCELLED if self._was_cancelled else NavError.NO_GOAL
            return FakeNavStatus(NavState.FAILED, why, 0.0, 0.0)
        if self.t0 is None:
            self.t0 = t
        scripted = self.fail_when(self.goal) if self.fail_when is not None else None
        if scripted is not None and t - self.t0 >= self.fail_after_s:
            return FakeNavStatus(NavState.FAILED, scripted, 0.0, 0.0)
        if self.fail_left > 0 and t - self.t0 >= self.fail_after_s:
            self.fail_left -= 1
            self.t0 = None
            return FakeNavStatus(NavState.FAILED, self.reason, 0.0, 0.0)
        x, y, yaw = pose
        gx, gy, gyaw = self.goal
        dist = math.hypot(gx - x, gy - y)
        if dist <= self.xy_tol:
            err = wrap_angle(gyaw - yaw)
            if abs(err) <= self.yaw_tol:
                return FakeNavStatus(NavState.SUCCEEDED, NavError.NONE, 0.0, 0.0)
            w = float(np.clip(2.0 * err, -self.max_w, self.max_w))
            return FakeNavStatus(NavState.RUNNING, NavError.NONE, 0.0, w, phase=NavPhase.ROTATE)
        heading = math.atan2(gy - y, gx - x)
        err = wrap_angle(heading - yaw)
        w = float(np.clip(2.0 * err, -self.max_w, self.max_w))
        v = min(self.max_v, dist) if abs(err) < 0.3 else 0.0
        return FakeNavStatus(NavState.RUNNING, NavError.NONE, v, w, phase=NavPhase.APPROACH)


class FakeRecovery:
    """A recovery motion with ``navigation``'s interface: drives (v, w) for ``duration_s``."""

    def __init__(
        self,
        kind: str,
        v: float = 0.0,
        w: float = 0.0,
        duration_s: float = 0.5,
        outcome: NavState = NavState.SUCCEEDED,
    ) -> None:
        self.kind, self.v, self.w, self.duration_s = kind, v, w, duration_s
        self.outcome = NavState(outcome)
        self.reason = ""
        self.t0 = 0.0

    def start(self, t: float, pose: Any) -> None:
        self.t0 = t

    def step(self, t: float, pose: Any, grid: Any) -> tuple[float, float, NavState]:
        if t - self.t0 >= self.duration_s:
            return 0.0, 0.0, self.outcome
        return self.v, self.w, NavState.RUNNING


@dataclass(frozen=True)
class FakeRecoveries:
    """The test kit's recovery factory: Spin turns, BackUp reverses and Wait stands still, each
    for a bounded time and without a grid (``FakeRecovery``); BackOut is navigation's real one
    with ``footprint`` and ``limits`` (it needs the grid its test builds). ``make_world`` builds
    it from the robot's spec; a test swaps in another footprint with ``world.use``."""

    footprint: Footprint
    limits: KinematicLimits

    @classmethod
    def for_spec(cls, spec: TurtleBot3Spec) -> FakeRecoveries:
        return cls(Footprint.by_model(spec.model), KinematicLimits.from_spec(spec))

    def __call__(self, request: RecoveryRequest) -> RecoveryMotion:
        match request:
            case SpinRequest(angle_rad=angle):
                return FakeRecovery("Spin", 0.0, math.copysign(1.0, angle), abs(angle))
            case BackUpRequest(distance_m=distance, speed_mps=speed):
                return FakeRecovery("BackUp", -speed, 0.0, distance / max(speed, 1e-3))
            case WaitRequest(duration_s=duration):
                return FakeRecovery("Wait", 0.0, 0.0, duration)
            case BackOutRequest(trail=trail, max_distance_m=distance, speed_mps=speed):
                return BackOutMotion(trail, self.footprint, distance, speed, limits=self.limits)
        raise TypeError(f"not a recovery request: {request!r}")


# --- costmap ------------------------------------------------------------------------------------
class FakeCostmap:
    """The costmap service without a grid: counts the evidence Perceive feeds it and builds
    ``grid`` (the string ``"grid"`` by default: the fake navigator needs no costmap), or what
    ``on_build(**arguments of build)`` returns. Pass a ``mapping.costmap.MissionCostmap`` to
    ``make_world(costmap=...)`` for the real one."""

    def __init__(self, grid: Any = "grid", on_build: Callable[..., Any] | None = None) -> None:
        self.grid = grid
        self.on_build = on_build
        self.observed = 0
        self.builds = 0

    def observe(self, points_xyz: np.ndarray, camera_xyz: np.ndarray) -> None:
        self.observed += 1

    def build(
        self,
        now_s: float,
        map_ids: np.ndarray,
        map_xyz: np.ndarray,
        memory: PointMemory,
        boxes: Sequence[Any] = (),
        path_xy: np.ndarray | None = None,
        goal_xy: Any = None,
        robot_xy: tuple[float, float] | None = None,
        live_xyz: np.ndarray | None = None,
        live_labels: np.ndarray | None = None,
    ) -> Any:
        self.builds += 1
        if self.on_build is not None:
            return self.on_build(
                now_s=now_s,
                map_ids=map_ids,
                map_xyz=map_xyz,
                memory=memory,
                boxes=boxes,
                path_xy=path_xy,
                goal_xy=goal_xy,
                robot_xy=robot_xy,
                live_xyz=live_xyz,
                live_labels=live_labels,
            )
        return self.grid


class CaptureList:
    """A capture sink that keeps (target, meta) of every accepted image in ``items``."""

    def __init__(self, items: list | None = None) -> None:
        self.items: list = items if items is not None else []

    def __call__(
        self, target: Target, frame: Any, labels: np.ndarray | None, meta: dict[str, Any]
    ) -> dict[str, Any]:
        self.items.append((target, meta))
        return meta


# --- assembling and ticking ---------------------------------------------------------------------
_world: World | None = None
"""The world ``make_world`` made last (what ``build`` and ``tick_until`` set nodes up with)."""


def make_world(
    columns: Sequence[FakeColumn] = (),
    robot: Robot | None = None,
    slam_states: StateScript = (TrackingState.OK,),
    navigator: GoalNavigator | None = None,
    params: MissionParams | None = None,
    captures: list | None = None,
    costmap: Costmap | None = None,
    **robot_kw: Any,
) -> World:
    """A mission of fakes: its services and fresh beliefs, installed on a fresh blackboard.
    Accepted images are appended to ``captures`` (a list you pass) as (target, meta). The
    constants of a tree loaded before (its ports' ``__const`` keys, written when it was built)
    are kept: a mission runner builds the tree first, and without them every constant port
    would fall back to its default."""
    global _world
    py_trees.blackboard.Blackboard.enable_activity_stream(0)
    storage = py_trees.blackboard.Blackboard.storage
    constants = {k: v for k, v in storage.items() if k.endswith("__const")}
    py_trees.blackboard.Blackboard.clear()
    py_trees.blackboard.Blackboard.enable_activity_stream(500)
    storage.update(constants)
    robot = robot or FakeRobot(**robot_kw)
    services = MissionServices(
        robot=robot,
        slam=ScriptedSlam(robot, slam_states),
        segmenter=FakeSegmenter(),
        mapper=FakeMapper(columns),
        navigator=navigator or FakeNavigator(),
        params=params or MissionParams(),
        costmap=costmap if costmap is not None else FakeCostmap(),
        recovery_factory=FakeRecoveries.for_spec(robot.spec),
        capture_sink=CaptureList(captures),
    )
    world = World(services)
    world.install()
    _world = world
    return world


def current_world() -> World:
    """The world ``make_world`` made last (RuntimeError before the first)."""
    if _world is None:
        raise RuntimeError("no test world: call behaviors.testing.make_world() first")
    return _world


def build(cls: type, name: str | None = None, **ports: Any) -> Any:
    """Instantiate a ported behaviour outside a tree file: ``"{key}"`` wires a port to the
    blackboard key ``/key``; any other value is a constant."""
    node = cls(name=name or cls.__name__)
    remap = {}
    for port_name, value in ports.items():
        if isinstance(value, str) and value.startswith("{") and value.endswith("}"):
            remap[port_name] = "/" + value[1:-1]
        else:
            remap[port_name] = "/" + CONST_PREFIX + str(value).replace(".", DOT_REPLACEMENT)
    node.setup_ports(port_remappings=remap, subtree_namespace="/")
    if _world is not None:
        node.setup(services=_world.services)
    return node


def tick_until(
    tree: py_trees.behaviour.Behaviour | py_trees.trees.BehaviourTree,
    predicate: Callable[[], bool],
    max_ticks: int = 1000,
    dt_s: float = 0.1,
) -> int:
    """Tick ``tree`` (and step the test world's robot by ``dt_s``) until ``predicate()`` holds;
    returns the number of ticks. AssertionError after ``max_ticks``. Leaves not set up with the
    world's services yet are set up first."""
    world = current_world()
    root = tree.root if isinstance(tree, py_trees.trees.BehaviourTree) else tree
    if any(
        isinstance(n, MissionBehaviour) and n._services is not world.services
        for n in root.iterate()
    ):
        setup_tree(root, world.services)
    robot = world.services.robot
    for i in range(1, max_ticks + 1):
        world.log.tick_index += 1
        root.tick_once()
        if predicate():
            return i
        robot.step(dt_s)
    raise AssertionError(f"predicate not reached in {max_ticks} ticks (root status {root.status})")


def status_is(node: py_trees.behaviour.Behaviour, *status: Status) -> Callable[[], bool]:
    """Predicate: ``node`` has one of ``status``."""
    return lambda: node.status in status


# --- static checks: mypy verifies that the fakes satisfy the services' Protocols ---------------
if TYPE_CHECKING:

    def _fakes_fit_the_protocols(robot: FakeRobot) -> None:
        slam: SlamSystem = ScriptedSlam(robot)
        segmenter: FrameSegmenter = FakeSegmenter()
        mapper: ColumnMap = FakeMapper()
        navigator: GoalNavigator = FakeNavigator()
        costmap: Costmap = FakeCostmap()
        recoveries: RecoveryFactory = FakeRecoveries.for_spec(robot.spec)
        sink: CaptureSink = CaptureList()
        del slam, segmenter, mapper, navigator, costmap, recoveries, sink
