"""Fault injection for the simulator: a spec parser and ``FaultyRobot``, a ``Robot`` wrapper.

A fault spec comes from ``--faults SPEC`` or a world's ``faults:`` mapping (the CLI's keys win)::

    drop=0.2,blackout=30:1.0,noise=0.01,holes=0.05,blur=9,slip=0.1,drift=0.02,kidnap=60:1.0,walker=1

| key | value (allowed) | effect |
|---|---|---|
| ``drop`` | share in [0, 1) | that share of camera frames never arrives |
| ``blackout`` | ``START:DURATION`` s, [0, 86400] : (0, 86400] | no camera frames from START for DURATION (sim clock) |
| ``noise`` (``depth_noise``) | k in [0, 0.1] m/m² | depth noise, sigma = k · z² (RealSense-like) |
| ``holes`` (``depth_holes``) | share in [0, 1) | that share of the depth image zeroed, in 8 × 8 px blocks |
| ``blur`` | [0, 100] px | horizontal motion blur of this length at full speed, ∝ current speed |
| ``slip`` | share in [0, 1) | the robot moves that much less than its wheels turn (odometry trusts the wheels) |
| ``drift`` | [-0.5, 0.5] rad/m | odometry heading error per metre travelled (left positive) |
| ``kidnap`` | ``TIME:DISTANCE`` s, m, [0, 86400] : (0, 50] | at TIME the robot is carried DISTANCE m to a free spot; odometry does not see it |
| ``walker`` | ``COUNT[:START]``, 0–20 : [0, 86400] s | people (cylinders, r 0.25 m) who cross the robot's path ahead of it and stop short of it; the first sets off at START s (default 15–25 s), the others every 25 s |
| ``low_texture`` | 0 / 1 | columns get the nearly uniform texture (applied to the world, see ``apply_to_world``) |

A value that is not a number, not finite (nan, inf) or outside its range is a ``FaultSpecError``
of one line naming the key and the allowed range; the bad value is quoted at most 80 characters
long, however large the structure a ``faults:`` mapping holds there.

Every random draw comes from ``numpy.random.default_rng([seed, k])``, so a run is reproducible.
"""

from __future__ import annotations

import math
import reprlib
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from core.camera import CameraIntrinsics, RgbdFrame
from robots.port import Odometry, Pose2D, Robot
from robots.spec import TurtleBot3Spec
from sim.sensor import motion_blur


class FaultSpecError(ValueError):
    """A fault spec that cannot be read; the message names the source and the culprit."""


@dataclass(frozen=True)
class Window:
    """A time window on the robot's clock (seconds)."""

    start_s: float
    duration_s: float

    def contains(self, t: float) -> bool:
        return self.start_s <= t < self.start_s + self.duration_s


@dataclass(frozen=True)
class Kidnap:
    """Carry the robot ``distance_m`` away at ``at_s`` (sim clock)."""

    at_s: float
    distance_m: float


@dataclass(frozen=True)
class FaultSpec:
    """Which faults to inject; all off by default."""

    drop: float = 0.0
    """Share of camera frames lost."""
    blackout: Window | None = None
    """Camera delivers nothing during this window."""
    depth_noise: float = 0.0
    """Depth noise coefficient k (sigma = k z², metres)."""
    depth_holes: float = 0.0
    """Share of the depth image invalidated (0), in blocks of ``HOLE_BLOCK_PX``."""
    blur: float = 0.0
    """Motion-blur length (px) at full speed; scales with |v|/v_max or |w|/w_max."""
    slip: float = 0.0
    """Share of wheel travel lost to slip."""
    drift: float = 0.0
    """Odometry heading drift, radians per metre travelled."""
    kidnap: Kidnap | None = None
    walker: int = 0
    """Number of people crossing the robot's path."""
    walker_start_s: float | None = None
    """When the first walker sets off (later ones every ``WALKER_EVERY_S``); None = seeded 15–25 s."""
    low_texture: bool = False
    """Uniform column textures (a world property)."""

    @property
    def active(self) -> bool:
        return self != FaultSpec()

    def describe(self) -> str:
        """The canonical spec string (``""`` when no fault is on); parses back to ``self``."""
        parts = []
        for key, value in asdict(self).items():
            if value == getattr(FaultSpec(), key) or key == "walker_start_s":
                continue
            if key == "walker" and self.walker_start_s is not None:
                value = f"{value}:{self.walker_start_s:g}"
            name = _CANONICAL[key]
            if isinstance(value, dict):
                value = ":".join(f"{v:g}" for v in value.values())
            elif isinstance(value, bool):
                value = int(value)
            elif isinstance(value, float):
                value = f"{value:g}"
            parts.append(f"{name}={value}")
        return ",".join(parts)


HOLE_BLOCK_PX = 8
WALKER_RADIUS_M = 0.25
WALKER_HEIGHT_M = 1.7
WALKER_SPEED_MPS = 0.4
WALKER_EVERY_S = 25.0
WALKER_CLEARANCE_M = 0.3
"""A walker stops when it would come closer than this to the robot's footprint."""
KIDNAP_CLEARANCE_M = 0.15
"""Free space required around the robot's footprint at the kidnap destination."""

_ALIASES = {
    "drop": "drop",
    "blackout": "blackout",
    "noise": "depth_noise",
    "depth_noise": "depth_noise",
    "holes": "depth_holes",
    "depth_holes": "depth_holes",
    "blur": "blur",
    "slip": "slip",
    "drift": "drift",
    "kidnap": "kidnap",
    "walker": "walker",
    "walkers": "walker",
    "low_texture": "low_texture",
}
_CANONICAL = {
    "drop": "drop",
    "blackout": "blackout",
    "depth_noise": "noise",
    "depth_holes": "holes",
    "blur": "blur",
    "slip": "slip",
    "drift": "drift",
    "kidnap": "kidnap",
    "walker": "walker",
    "low_texture": "low_texture",
}
_KEYS = ", ".join(sorted(_CANONICAL.values()))


_SHOW_CHARS = 80
"""Longest quote of a bad value in an error message."""

_DAY_S = 86400.0
"""Latest fault time accepted (s): no mission runs a day of robot time."""


def _show(raw: Any) -> str:
    """``raw`` quoted for an error message: at most ``_SHOW_CHARS`` characters, computed in
    bounded time and memory however large or deeply nested ``raw`` is."""
    if isinstance(raw, str):
        text = raw
    else:
        r = reprlib.Repr()
        r.maxlevel, r.maxstring, r.maxother = 3, _SHOW_CHARS, _SHOW_CHARS
        r.maxlist = r.maxtuple = r.maxdict = r.maxset = 6
        try:
            text = r.repr(raw)
        except ValueError:  # an int too long to print (sys.get_int_max_str_digits)
            text = f"<{type(raw).__name__}>"
    text = "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in text[: 4 * _SHOW_CHARS])
    return text if len(text) <= _SHOW_CHARS else text[: _SHOW_CHARS - 3] + "..."


@dataclass(frozen=True)
class _Range:
    """The values a fault parameter accepts: ``lo``..``hi`` with open or closed ends."""

    lo: float
    hi: float
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""

    def __contains__(self, v: float) -> bool:
        above = v > self.lo if self.lo_open else v >= self.lo
        below = v < self.hi if self.hi_open else v <= self.hi
        return above and below

    def __str__(self) -> str:
        text = (
            f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}{')' if self.hi_open else ']'}"
        )
        return f"{text} {self.unit}" if self.unit else text


_SHARE = _Range(0.0, 1.0, hi_open=True)
_RANGES: dict[str, _Range] = {
    "drop": _SHARE,
    "depth_holes": _SHARE,
    "slip": _SHARE,
    "depth_noise": _Range(0.0, 0.1, unit="m/m²"),
    "blur": _Range(0.0, 100.0, unit="px"),
    "drift": _Range(-0.5, 0.5, unit="rad/m"),
    "blackout.start": _Range(0.0, _DAY_S, unit="s"),
    "blackout.duration": _Range(0.0, _DAY_S, lo_open=True, unit="s"),
    "kidnap.at": _Range(0.0, _DAY_S, unit="s"),
    "kidnap.distance": _Range(0.0, 50.0, lo_open=True, unit="m"),
    "walker.count": _Range(0.0, 20.0),
    "walker.start": _Range(0.0, _DAY_S, unit="s"),
}
"""Allowed values per parameter (``key.PART`` for the parts of ``START:DURATION`` and the
like): wide enough for any plausible robot or camera, narrow enough that a typo (a blur the size
of the image, a kidnap off the map, a drift that spins the odometry) is refused."""


def _number(src: str, key: str, raw: Any, what: str, allowed: _Range, shown: Any = None) -> float:
    """``raw`` as a finite number within ``allowed``; else a FaultSpecError naming ``key``, the
    value (``shown``, default ``raw``) and the allowed range."""
    value = math.nan
    if not isinstance(raw, bool):
        try:
            value = float(raw)
        except (TypeError, ValueError, OverflowError):
            pass
    if not (math.isfinite(value) and value in allowed):
        raw = raw if shown is None else shown
        raise FaultSpecError(f"{src}: {key}={_show(raw)}: expected {what} in {allowed}")
    return value


def _parts(src: str, key: str, raw: Any, form: str) -> list[Any]:
    """The ``A:B`` parts of a string value, or the items of a list value."""
    if isinstance(raw, (list, tuple)):
        return list(raw)
    if isinstance(raw, (str, int, float)) and not isinstance(raw, bool):
        return str(raw).split(":")
    raise FaultSpecError(f"{src}: {key}={_show(raw)}: expected {form}")


def _pair(
    src: str, key: str, field_name: str, raw: Any, names: tuple[str, str]
) -> tuple[float, float]:
    form = f"{names[0].upper()}:{names[1].upper()}"
    if isinstance(raw, Mapping):
        if set(raw) != set(names):
            raise FaultSpecError(
                f"{src}: {key}: expected keys {names[0]} and {names[1]}, got "
                f"{_show(sorted(map(str, raw)))}"
            )
        parts = [raw[names[0]], raw[names[1]]]
    else:
        parts = _parts(src, key, raw, form)
    if len(parts) != 2:
        raise FaultSpecError(f"{src}: {key}={_show(raw)}: expected {form}")
    a, b = (
        _number(src, key, p, name.upper(), _RANGES[f"{field_name}.{name}"], raw)
        for p, name in zip(parts, names)
    )
    return a, b


def _value(src: str, field_name: str, key: str, raw: Any) -> Any:
    if field_name in ("drop", "depth_holes", "slip"):
        return _number(src, key, raw, "a share", _RANGES[field_name])
    if field_name in ("depth_noise", "blur", "drift"):
        return _number(src, key, raw, "a number", _RANGES[field_name])
    if field_name == "blackout":
        return Window(*_pair(src, key, field_name, raw, ("start", "duration")))
    if field_name == "kidnap":
        return Kidnap(*_pair(src, key, field_name, raw, ("at", "distance")))
    if field_name == "walker":
        parts = _parts(src, key, raw, "COUNT or COUNT:START")
        if len(parts) > 2:
            raise FaultSpecError(f"{src}: {key}={_show(raw)}: expected COUNT or COUNT:START")
        count = _RANGES["walker.count"]
        v = _number(src, key, parts[0], "a whole number of walkers", count, raw)
        if v != int(v):
            raise FaultSpecError(
                f"{src}: {key}={_show(raw)}: expected a whole number of walkers in {count}"
            )
        start = None
        if len(parts) == 2:
            start = _number(src, key, parts[1], "START", _RANGES["walker.start"], raw)
        return int(v), start
    if field_name == "low_texture":
        if isinstance(raw, bool):
            return raw
        text = str(raw).lower() if isinstance(raw, (str, int, float)) else ""
        if text in ("0", "1", "true", "false", "yes", "no"):
            return text in ("1", "true", "yes")
        raise FaultSpecError(f"{src}: {key}={_show(raw)}: expected 0 or 1")
    raise AssertionError(field_name)  # pragma: no cover


def parse_faults(
    spec: str | Mapping[str, Any] | None, source: str = "--faults", base: FaultSpec | None = None
) -> FaultSpec:
    """A ``key=value,...`` string or a ``faults:`` mapping as a ``FaultSpec``.

    ``base`` supplies the values the spec does not set (a world's faults under ``--faults``).
    ``source`` names where the spec came from in error messages (``viaduct_2.yaml: faults``).
    """
    out = base or FaultSpec()
    if spec is None:
        return out
    items: list[tuple[str, Any]]
    if isinstance(spec, Mapping):
        items = [(k if isinstance(k, str) else _show(k), v) for k, v in spec.items()]
    elif isinstance(spec, str):
        text = spec.strip()
        if text.lower() in ("", "none", "off"):
            return out
        items = []
        for part in text.split(","):
            part = part.strip()
            if not part:
                continue
            key, eq, raw = part.partition("=")
            if not eq:
                raise FaultSpecError(
                    f"{source}: {_show(part)!r}: expected key=value (keys: {_KEYS})"
                )
            items.append((key.strip(), raw.strip()))
    else:
        raise FaultSpecError(f"{source}: expected a mapping or a key=value string")
    changes: dict[str, Any] = {}
    for key, raw in items:
        name = _ALIASES.get(key.lower())
        if name is None:
            raise FaultSpecError(
                f"{source}: {_show(key)!r}: unknown fault (expected one of {_KEYS})"
            )
        value = _value(source, name, key, raw)
        if name == "walker":
            changes["walker"], changes["walker_start_s"] = value
        else:
            changes[name] = value
    return replace(out, **changes)


def resolve_faults(world: Any | None, cli_spec: str | None) -> FaultSpec:
    """The world's ``faults:`` mapping overridden by ``--faults``."""
    base = FaultSpec()
    if world is not None and getattr(world, "faults", None):
        where = getattr(world, "path", None) or getattr(world, "name", "world")
        base = parse_faults(world.faults, f"{where}: faults")
    return parse_faults(cli_spec, "--faults", base)


def apply_to_world(world: Any, spec: FaultSpec) -> Any:
    """The world with the faults that belong to it (``low_texture``) applied."""
    if spec.low_texture and not getattr(world, "low_texture", False):
        return replace(world, low_texture=True)
    return world


# ---------------------------------------------------------------------------------------------
# image faults: functions on arrays


def add_depth_noise(depth_m: np.ndarray, k: float, rng: np.random.Generator) -> np.ndarray:
    """Gaussian depth noise with sigma = k z² on valid pixels; invalid stays 0, never negative."""
    noise = rng.standard_normal(depth_m.shape).astype(np.float32)
    out = depth_m + noise * np.float32(k) * depth_m * depth_m
    return np.where(depth_m > 0, np.maximum(out, 0.0), 0.0).astype(np.float32)


def punch_holes(
    depth_m: np.ndarray, share: float, rng: np.random.Generator, block_px: int = HOLE_BLOCK_PX
) -> np.ndarray:
    """Zero ``share`` of the depth image in ``block_px`` squares (each block independently)."""
    h, w = depth_m.shape
    gh, gw = -(-h // block_px), -(-w // block_px)
    cells = rng.random((gh, gw)) < share
    mask = np.repeat(np.repeat(cells, block_px, 0), block_px, 1)[:h, :w]
    out = depth_m.copy()
    out[mask] = 0.0
    return out


# ---------------------------------------------------------------------------------------------
# the wrapper


@dataclass
class _Walker:
    start_t: float
    obstacle_id: int | None = None
    pos: np.ndarray = field(default_factory=lambda: np.zeros(2))
    goal: np.ndarray = field(default_factory=lambda: np.zeros(2))
    done: bool = False


class FaultyRobot(Robot):
    """Wraps a robot (normally ``SimRobot``) and injects the faults of a ``FaultSpec``.

    Camera faults act in ``get_frame()``; slip acts on ``drive()`` and, with drift, on the
    reported odometry (integrated from the inner robot's odometry increments); kidnap and walkers
    act in ``step()`` through ``teleport`` / ``add_obstacle`` / ``move_obstacle`` of the
    simulator. Everything else (``T_world_cam``, ``scene_mesh``, …) passes through.
    """

    def __init__(self, robot: Robot, spec: FaultSpec, seed: int = 0) -> None:
        self.inner = robot
        self.fault_spec = spec
        self.seed = seed
        self._rng_drop = np.random.default_rng([seed, 101])
        self._rng_img = np.random.default_rng([seed, 102])
        self._rng_world = np.random.default_rng([seed, 103])
        self.counts = {
            "frames_in": 0,
            "frames_dropped": 0,
            "frames_blacked_out": 0,
            "frames_altered": 0,
            "kidnaps": 0,
            "kidnap_skipped": 0,
            "walker_starts": 0,
            "walker_waits": 0,
        }
        self.kidnap_from_to: tuple[Pose2D, Pose2D] | None = None
        self._kidnap_done = spec.kidnap is None
        first = spec.walker_start_s
        if first is None:
            first = 15.0 + float(self._rng_world.uniform(0.0, 10.0))
        self._walkers = [_Walker(start_t=first + WALKER_EVERY_S * i) for i in range(spec.walker)]
        odom = robot.get_odometry()
        self._inner_prev = odom.pose
        self._odom = odom.pose
        self._odom_vel = (odom.v_mps, odom.w_radps)
        self._cmd = (0.0, 0.0)

    # attributes of the port come from the wrapped robot
    @property
    def spec(self) -> TurtleBot3Spec:  # type: ignore[override]
        return self.inner.spec

    @property
    def intrinsics(self) -> CameraIntrinsics:  # type: ignore[override]
        return self.inner.intrinsics

    @property
    def T_base_cam(self) -> np.ndarray:
        return self.inner.T_base_cam

    def __getattr__(self, name: str) -> Any:
        if name == "inner":  # during construction / unpickling
            raise AttributeError(name)
        return getattr(self.inner, name)

    # the tilt head and the inspection stream are the inner robot's (the port's defaults would
    # hide them: __getattr__ only sees names the class lacks)
    def tilt_rad(self) -> float:
        return self.inner.tilt_rad()

    def set_tilt(self, tilt_rad: float) -> None:
        self.inner.set_tilt(tilt_rad)

    def lift_m(self) -> float:
        return self.inner.lift_m()

    def set_lift(self, lift_m: float) -> None:
        self.inner.set_lift(lift_m)

    def capture_image(self) -> Any:
        return self.inner.capture_image()

    def capture_intrinsics(self) -> Any:
        return self.inner.capture_intrinsics()

    def capture_depth(self) -> Any:
        return self.inner.capture_depth()

    @property
    def camera_readout_s(self) -> float:
        return self.inner.camera_readout_s

    def setup(self) -> None:
        self.inner.setup()

    def close(self) -> None:
        self.inner.close()

    def collisions(self) -> int:
        return self.inner.collisions()

    def ground_truth_pose(self) -> Pose2D | None:
        return self.inner.ground_truth_pose()

    def now(self) -> float:
        return self.inner.now()

    def drive(self, v_mps: float, w_radps: float) -> None:
        self._cmd = (float(v_mps), float(w_radps))
        keep = 1.0 - self.fault_spec.slip
        self.inner.drive(v_mps * keep, w_radps * keep)

    def step(self, dt_s: float) -> None:
        self.inner.step(dt_s)
        self._update_odometry(dt_s)
        t = self.inner.now()
        spec = self.fault_spec
        if not self._kidnap_done and spec.kidnap is not None and t >= spec.kidnap.at_s:
            self._kidnap_done = True
            self._do_kidnap(spec.kidnap.distance_m)
        for walker in self._walkers:
            if not walker.done and t >= walker.start_t:
                self._walk(walker, dt_s)

    # --- odometry: slip and drift ------------------------------------------------------------
    def _update_odometry(self, dt_s: float) -> None:
        """Integrate the inner odometry's increment, scaled back to wheel travel, plus drift."""
        spec = self.fault_spec
        cur = self.inner.get_odometry()
        prev = self._inner_prev
        self._inner_prev = cur.pose
        c, s = math.cos(prev.yaw), math.sin(prev.yaw)
        dx, dy = cur.pose.x - prev.x, cur.pose.y - prev.y
        fwd, side = c * dx + s * dy, -s * dx + c * dy  # increment in the previous body frame
        dyaw = math.remainder(cur.pose.yaw - prev.yaw, 2 * math.pi)
        scale = 1.0 / (1.0 - spec.slip)
        fwd, side, dyaw = fwd * scale, side * scale, dyaw * scale
        dyaw += spec.drift * math.hypot(fwd, side)
        o = self._odom
        # compose at the midpoint heading (exact for straight lines, second order otherwise)
        mid = o.yaw + 0.5 * dyaw
        cm, sm = math.cos(mid), math.sin(mid)
        self._odom = Pose2D(
            o.x + cm * fwd - sm * side,
            o.y + sm * fwd + cm * side,
            math.remainder(o.yaw + dyaw, 2 * math.pi),
        )
        v = cur.v_mps * scale
        self._odom_vel = (v, cur.w_radps * scale + spec.drift * abs(v))

    def get_odometry(self) -> Odometry:
        return Odometry(self.inner.now(), self._odom, *self._odom_vel)

    # --- camera faults ------------------------------------------------------------------------
    def get_frame(self) -> RgbdFrame | None:
        frame = self.inner.get_frame()
        if frame is None:
            return None
        spec = self.fault_spec
        self.counts["frames_in"] += 1
        if spec.blackout is not None and spec.blackout.contains(frame.t):
            self.counts["frames_blacked_out"] += 1
            return None
        if spec.drop > 0 and self._rng_drop.random() < spec.drop:
            self.counts["frames_dropped"] += 1
            return None
        rgb, depth = frame.rgb, frame.depth_m
        if spec.depth_noise > 0:
            depth = add_depth_noise(depth, spec.depth_noise, self._rng_img)
        if spec.depth_holes > 0:
            depth = punch_holes(depth, spec.depth_holes, self._rng_img)
        if spec.blur > 0:
            rgb = motion_blur(rgb, self.blur_length_px())
        if rgb is frame.rgb and depth is frame.depth_m:
            return frame
        self.counts["frames_altered"] += 1
        return RgbdFrame(frame.t, rgb, depth, frame.intrinsics, frame.gt_labels)

    def blur_length_px(self) -> int:
        """Blur length for the current motion: ``blur`` x the larger of |v|/v_max, |w|/w_max."""
        v, w = self._true_velocity()
        s = self.spec
        frac = max(abs(v) / s.max_linear_mps, abs(w) / s.max_angular_radps)
        return int(round(self.fault_spec.blur * min(1.0, frac)))

    def _true_velocity(self) -> tuple[float, float]:
        vel = getattr(self.inner, "velocity", None)
        if isinstance(vel, tuple):
            return float(vel[0]), float(vel[1])
        odom = self.inner.get_odometry()
        return odom.v_mps, odom.w_radps

    # --- world faults (simulator only) --------------------------------------------------------
    def _is_free(self, xy: np.ndarray, radius_m: float) -> bool:
        from sim.world import circle_polygon, clutter_footprint, column_footprint, polygons_overlap

        world = getattr(self.inner, "world", None)
        if world is None:
            return True
        disk = circle_polygon(float(xy[0]), float(xy[1]), radius_m)
        shapes = [column_footprint(c) for c in world.columns]
        shapes += [clutter_footprint(c) for c in world.clutter]
        return not any(polygons_overlap(disk, shape) for shape in shapes)

    def _do_kidnap(self, distance_m: float) -> None:
        gt = self.inner.ground_truth_pose()
        teleport = getattr(self.inner, "teleport", None)
        if gt is None or teleport is None:
            self.counts["kidnap_skipped"] += 1
            return
        r = self.spec.footprint_radius_m + KIDNAP_CLEARANCE_M
        a0 = float(self._rng_world.uniform(0.0, 2 * math.pi))
        for k in range(16):
            a = a0 + k * 2 * math.pi / 16
            xy = np.array([gt.x + distance_m * math.cos(a), gt.y + distance_m * math.sin(a)])
            if self._is_free(xy, r) and not self._near_walker(xy, r):
                dest = Pose2D(float(xy[0]), float(xy[1]), gt.yaw)
                teleport(dest)
                self.kidnap_from_to = (gt, dest)
                self.counts["kidnaps"] += 1
                return
        self.counts["kidnap_skipped"] += 1

    def _near_walker(self, xy: np.ndarray, r: float) -> bool:
        return any(
            w.obstacle_id is not None and float(np.hypot(*(w.pos - xy))) < r + WALKER_RADIUS_M
            for w in self._walkers
        )

    def _walk(self, walker: _Walker, dt_s: float) -> None:
        """Spawn a walker ahead of the robot, walk it across the robot's path, then remove it."""
        gt = self.inner.ground_truth_pose()
        if gt is None or not hasattr(self.inner, "add_obstacle"):
            walker.done = True
            return
        robot_xy = np.array([gt.x, gt.y])
        if walker.obstacle_id is None:
            fwd = np.array([math.cos(gt.yaw), math.sin(gt.yaw)])
            left = np.array([-fwd[1], fwd[0]])
            side = 1.0 if self._rng_world.random() < 0.5 else -1.0
            for ahead in (2.0, 1.5, 2.5, 3.0):
                start = robot_xy + ahead * fwd + side * 2.5 * left
                goal = robot_xy + ahead * fwd - side * 2.5 * left
                pts = [start + (goal - start) * u for u in np.linspace(0.0, 1.0, 11)]
                if all(self._is_free(p, WALKER_RADIUS_M + 0.05) for p in pts):
                    break
            else:
                walker.start_t += 5.0  # no room here; try again later
                return
            walker.pos, walker.goal = start, goal
            walker.obstacle_id = self.inner.add_obstacle(  # type: ignore[attr-defined]
                "cylinder",
                float(start[0]),
                float(start[1]),
                (2 * WALKER_RADIUS_M, 2 * WALKER_RADIUS_M, WALKER_HEIGHT_M),
                0.0,
                1,
            )
            self.counts["walker_starts"] += 1
            return
        to_goal = walker.goal - walker.pos
        dist = float(np.hypot(*to_goal))
        if dist < 1e-3:
            self.inner.remove_obstacle(walker.obstacle_id)  # type: ignore[attr-defined]
            walker.obstacle_id, walker.done = None, True
            return
        nxt = walker.pos + to_goal / dist * min(dist, WALKER_SPEED_MPS * dt_s)
        keep_out = self.spec.footprint_radius_m + WALKER_RADIUS_M + WALKER_CLEARANCE_M
        if float(np.hypot(*(nxt - robot_xy))) < keep_out:
            self.counts["walker_waits"] += 1  # a person stops rather than walk into the robot
            return
        walker.pos = nxt
        self.inner.move_obstacle(walker.obstacle_id, float(nxt[0]), float(nxt[1]))  # type: ignore[attr-defined]

    def walker_positions(self) -> list[tuple[float, float]]:
        """Where the walkers on the floor are now (world frame)."""
        return [
            (float(w.pos[0]), float(w.pos[1])) for w in self._walkers if w.obstacle_id is not None
        ]

    def stats(self) -> dict[str, Any]:
        """What was injected, for the summary."""
        return {"faults": self.fault_spec.describe(), **self.counts}


def wrap_with_faults(robot: Robot, spec: FaultSpec, seed: int = 0) -> Robot:
    """``FaultyRobot(robot, spec, seed)`` when any fault is on, else ``robot`` itself."""
    if not spec.active or (spec.low_texture and replace(spec, low_texture=False) == FaultSpec()):
        return robot
    return FaultyRobot(robot, spec, seed)


def make_sim_robot(
    world: Any,
    faults: str | Mapping[str, Any] | None = None,
    seed: int = 0,
    width: int | None = None,
    height: int | None = None,
) -> tuple[Robot, Any]:
    """``SimRobot`` for ``world`` (a ``World`` or a world name/file) with the world's ``faults:``
    and ``faults`` (``--faults``; wins) applied: the one call a runner needs for ``--faults``."""
    from sim.robot import SimRobot
    from sim.world import load_world

    w = world if hasattr(world, "columns") else load_world(world)
    base = resolve_faults(w, None)
    spec = parse_faults(faults, "--faults", base) if faults is not None else base
    w = apply_to_world(w, spec)
    sim = SimRobot(w, seed=seed, width=width, height=height)
    return wrap_with_faults(sim, spec, seed=seed), w
