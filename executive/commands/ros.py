"""``bridge-inspect ros``: the ROS 2 side.

``ros sim --world W`` runs the simulator as a stand-in TurtleBot3 + RealSense over DDS;
``ros executive`` runs the mission against whatever robot answers on the topics (the same as
``run --robot ros2``, with the driver's options), with a stop guard in a process of its own;
``ros stop-guard`` runs that guard alone. All take standard ROS arguments last
(``--ros-args -r /cmd_vel:=/robot/cmd_vel -p name:=value --params-file F``) and keep DDS on
this host unless ``ROS_AUTOMATIC_DISCOVERY_RANGE`` says otherwise.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
from collections.abc import Iterator
from pathlib import Path
from typing import Any


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "ros",
        help="ROS 2: the simulator as a robot over DDS, or the executive against a robot",
        description="ROS 2 Jazzy: `ros sim` publishes the simulator as TurtleBot3 + RealSense "
        "topics; `ros executive` runs the mission against those topics (sim or real robot).",
    )
    sub = p.add_subparsers(dest="ros_command", metavar="{sim,executive,stop-guard}", required=True)

    s = sub.add_parser("sim", help="run the simulator as a TurtleBot3 + RealSense over DDS")
    s.add_argument("--world", default="viaduct_2", help="world file or shipped name")
    s.add_argument("--seed", type=int, default=0, help="simulation seed")
    s.add_argument(
        "--resolution", default=None, metavar="WxH", help="camera resolution, e.g. 320x240"
    )
    s.add_argument(
        "--rtf", type=float, default=1.0, help="real-time factor to hold (0 = as fast as possible)"
    )
    s.add_argument(
        "--duration", type=float, default=None, metavar="S", help="stop after S sim seconds"
    )
    s.add_argument("--faults", default=None, metavar="SPEC", help="inject faults (see sim.faults)")
    s.add_argument(
        "--cmd-timeout",
        type=float,
        default=0.0,
        metavar="S",
        help="stop the wheels when no /cmd_vel came for S sim seconds (0: hold, as TurtleBot3)",
    )
    s.add_argument(
        "--tilt-head",
        action="store_true",
        help="mount the camera on a tilt head (/tilt_controller/commands, /joint_states)",
    )
    s.add_argument(
        "--capture-period",
        type=float,
        default=0.0,
        metavar="S",
        help="publish the full-resolution inspection stream every S sim seconds (0: off)",
    )
    s.add_argument("--out", type=Path, default=None, help="write bridge_summary.json here")
    _common(s)
    s.set_defaults(func=handle_sim)

    e = sub.add_parser(
        "executive",
        help="run the mission against the ROS 2 topics",
        description="Run the mission against the ROS 2 topics. Every configuration key "
        "(`run --list-keys`) and every driver setting is a ROS parameter of the node "
        "(`--ros-args -p slam.compass:=false -p cmd_vel_topic:=/robot/cmd_vel`); the flags "
        "below set their defaults.",
    )
    e.add_argument("--tree", default=None, help="tree file or shipped tree name (key tree)")
    e.add_argument("--out", type=Path, default=None, help="output folder (default: out/ros)")
    e.add_argument("--seed", default=None, metavar="N", help="seed recorded in the summary")
    e.add_argument(
        "--standoff", default=None, metavar="M", help="face stand-off, m (key mission.standoff_m)"
    )
    e.add_argument("--max-sim-time", default=None, metavar="S", help="end after S robot seconds")
    e.add_argument("--resume", type=Path, default=None, metavar="DIR", help="continue DIR")
    time_group = e.add_mutually_exclusive_group()
    time_group.add_argument(
        "--sim-time", dest="use_sim_time", action="store_const", const=True, default=None,
        help="follow /clock (default: on when /clock is published)",
    )  # fmt: skip
    time_group.add_argument(
        "--wall-time", dest="use_sim_time", action="store_const", const=False,
        help="ignore /clock",
    )  # fmt: skip
    e.add_argument(
        "--watchdog", type=float, default=0.5, metavar="S", help="zero twist after S s without data"
    )
    e.add_argument(
        "--setup-timeout", type=float, default=30.0, metavar="S", help="wait S s for the topics"
    )
    e.add_argument("--model", default="burger", help="TurtleBot3 model (burger, waffle_pi)")
    e.add_argument(
        "--segmenter",
        default=None,
        metavar="KIND",
        help="model (the shipped network) or oracle (the labels `ros sim` publishes)",
    )
    e.add_argument("--rrd", metavar="FILE", default=None, help="record the live view to .rrd")
    e.add_argument("--quiet", action="store_true", help="no progress lines")
    e.add_argument(
        "--no-stop-guard",
        dest="stop_guard",
        action="store_false",
        help="do not start the stop guard process (zeros /cmd_vel if the executive dies)",
    )
    e.add_argument(
        "--stop-guard-timeout",
        type=float,
        default=None,
        metavar="S",
        help="the guard zeros /cmd_vel after S s of silence following a non-zero command "
        "(default: the guard's)",
    )
    _common(e)
    e.set_defaults(func=handle_executive)

    from robots.ros2.stop_guard import add_arguments

    g = sub.add_parser(
        "stop-guard",
        help="zero /cmd_vel when it goes silent after a non-zero command",
        description="The stop guard `ros executive` starts, on its own: publishes a zero "
        "command when the command topic goes silent after a non-zero command, or when "
        "--parent-pid ends.",
    )
    add_arguments(g)
    g.set_defaults(func=handle_stop_guard)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: the environment's)"
    )
    p.add_argument(
        "--twist",
        action="store_true",
        help="/cmd_vel as geometry_msgs/Twist instead of TwistStamped",
    )
    p.add_argument(
        "--ros-args",
        dest="ros_args",
        nargs=argparse.REMAINDER,
        default=None,
        help="standard ROS arguments, last on the line: -r FROM:=TO, -p NAME:=VALUE, "
        "--params-file FILE (docs/ros2.md lists the parameters)",
    )


def _resolution(text: str | None) -> tuple[int | None, int | None]:
    if not text:
        return None, None
    try:
        w, h = text.lower().split("x")
        return int(w), int(h)
    except ValueError:
        raise ValueError(f"--resolution {text}: expected WxH, e.g. 320x240") from None


def handle_sim(args: argparse.Namespace) -> int:
    from robots.ros2 import check_domain_id
    from robots.ros2.sim_bridge import BridgeConfig, run_bridge
    from sim.faults import apply_to_world, resolve_faults, wrap_with_faults
    from sim.robot import SimParams, SimRobot
    from sim.world import load_world

    check_domain_id(args.domain_id)
    if args.rtf < 0:
        raise ValueError(f"--rtf {args.rtf}: must be >= 0")
    if not args.capture_period >= 0:
        raise ValueError(f"--capture-period {args.capture_period}: must be >= 0")
    width, height = _resolution(args.resolution)
    world = load_world(args.world)
    faults = resolve_faults(world, args.faults)
    world = apply_to_world(world, faults)
    options = SimParams(tilt_head=bool(args.tilt_head))
    sim = SimRobot(world, seed=args.seed, width=width, height=height, options=options)
    robot = wrap_with_faults(sim, faults, seed=args.seed)
    cfg = BridgeConfig(
        rtf=args.rtf,
        twist_stamped=not args.twist,
        cmd_timeout_s=args.cmd_timeout,
        duration_s=args.duration,
        domain_id=args.domain_id,
        step_s=1.0 / world.camera.rate_hz,
        ros_args=tuple(args.ros_args or ()),
        capture_period_s=float(args.capture_period),
    )
    print(
        f"ros sim: {world.name} seed {args.seed} {sim.intrinsics.width}x{sim.intrinsics.height} "
        f"@ {world.camera.rate_hz:g} Hz, rtf {args.rtf:g}"
        + (f", faults {faults.describe()}" if faults.active else ""),
        flush=True,
    )
    summary = run_bridge(robot, cfg, args.out)
    print(
        f"ros sim: {summary['outcome']} after {summary['sim_time_s']:.1f} s sim "
        f"({summary['wall_time_s']:.1f} s wall), {summary['counts']['frames']} frames, "
        f"{summary['counts']['cmd_vel']} cmd_vel, {summary['collisions']} collisions",
        flush=True,
    )
    return 130 if summary["outcome"] == "interrupted" else 0


@contextlib.contextmanager
def inspection_outputs(robot: Any) -> Iterator[None]:
    """While the runner builds its live view, tee it into the robot's ``/inspection/*``
    publishers (the runner makes every live-view call on one object; this adds the ROS one)."""
    from executive.viz import MissionViz
    from robots.ros2.inspection import TeeViz

    original = MissionViz.__dict__["create"]

    def create(*a: Any, **kw: Any) -> Any:
        viz = original.__func__(*a, **kw)
        sink = getattr(robot, "inspection", None)
        return TeeViz(viz, sink) if sink is not None else viz

    MissionViz.create = staticmethod(create)  # type: ignore[method-assign]
    try:
        yield
    finally:
        MissionViz.create = original  # type: ignore[method-assign]


MISSION_NOT_PARAMETERS = ("world", "robot.", "viz.")
"""Configuration keys (or section prefixes) that are not parameters of the ROS node: the
simulator's, and the live view's (``--rrd``)."""
EXECUTIVE_FLAGS = (
    ("tree", "--tree", "tree"),
    ("seed", "--seed", "seed"),
    ("standoff", "--standoff", "mission.standoff_m"),
    ("max_sim_time", "--max-sim-time", "max_sim_time_s"),
    ("segmenter", "--segmenter", "segmentation.kind"),
)
"""(argparse dest, flag, configuration key) of the flags of ``ros executive``."""


def _ros_value(value: Any) -> Any:
    """A configuration value as a ROS parameter value (None: not set). A parameter block held by
    value (``mapping.box.circle``) has no ROS type: it is declared unset, and set with
    ``--config`` / ``--set`` instead."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return None
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, tuple):
        return list(value) if value else None
    return value


def mission_parameters(robot: Any, cfg: Any) -> list[tuple[str, Any, str]]:
    """Declare every configuration key (but ``MISSION_NOT_PARAMETERS``) as a parameter of the
    robot's node, default ``cfg``'s value; returns ``(key, typed value, source)`` of those that
    ``-p`` or a params file set."""
    from executive import config as C

    requested = []
    for key, _tp, _default, doc in C.describe(cfg):
        if any(key == k or (k.endswith(".") and key.startswith(k)) for k in MISSION_NOT_PARAMETERS):
            continue
        value = cfg
        for name in key.split("."):
            value = getattr(value, name)
        default = _ros_value(value)
        got = robot.declare_parameter(key, default, doc)
        if got != default:
            requested.append((key, C.check_value(got, C.key_type(key), key, "ROS parameter"), key))
    return requested


def resolve_mission(args: argparse.Namespace, robot: Any) -> Any:
    """The mission's configuration: the run folder's (``--resume``) or the defaults, then the
    flags, then the node's parameters; a resumed run refuses a setting that contradicts it."""
    import dataclasses

    from executive import config as C

    requested: list[tuple[str, Any, str]] = [("robot.kind", "ros2", "ros executive")]
    for dest, flag, key in EXECUTIVE_FLAGS:
        text = getattr(args, dest)
        if text is not None:
            requested.append((key, C.check_flag(flag, key, str(text)), f"{flag} {text}"))
    if args.rrd is not None:
        requested += [("viz.mode", "rrd", "--rrd"), ("viz.rrd_path", Path(args.rrd), "--rrd")]
    if args.quiet:
        requested.append(("progress", False, "--quiet"))
    base = C.read_run_config(args.resume) if args.resume is not None else C.MissionConfig()
    cfg = C.apply(base, {k: v for k, v, _ in requested}, "the command line")
    from_ros = mission_parameters(robot, cfg)
    for key, value, _ in from_ros:
        cfg = C.apply(cfg, {key: value}, f"ROS parameter {key}")
    if args.resume is not None:
        C.check_resume(base, requested + from_ros, args.resume)
    if args.resume is not None and args.out is not None and args.out != args.resume:
        raise ValueError("--resume DIR continues DIR: leave out --out or give the same folder")
    out = args.resume or args.out or Path("out/ros")
    return dataclasses.replace(cfg, out=out, resume=args.resume is not None)


def handle_stop_guard(args: argparse.Namespace) -> int:
    from robots.ros2.stop_guard import run_from_args

    return run_from_args(args)


def handle_executive(args: argparse.Namespace) -> int:
    from executive.mission.runner import exit_code, run_mission
    from robots.ros2 import check_domain_id
    from robots.ros2.driver import Ros2Config, Ros2Robot, Ros2SetupError
    from robots.ros2.sim_bridge import LABELS_TOPIC
    from robots.ros2.stop_guard import StopGuardConfig, StopGuardProcess
    from robots.spec import TurtleBot3Spec
    from trees.loader import load_tree

    check_domain_id(args.domain_id)
    if args.watchdog <= 0:
        raise ValueError(f"--watchdog {args.watchdog}: must be > 0")
    guard_timeout = StopGuardConfig().timeout_s
    if args.stop_guard_timeout is not None:
        guard_timeout = StopGuardConfig(timeout_s=args.stop_guard_timeout).timeout_s
    spec = TurtleBot3Spec.by_name(args.model)
    robot = Ros2Robot(
        Ros2Config(
            twist_stamped=not args.twist,
            watchdog_timeout_s=args.watchdog,
            use_sim_time=args.use_sim_time,
            setup_timeout_s=args.setup_timeout,
            domain_id=args.domain_id,
            spec=spec,
            ros_args=tuple(args.ros_args or ()),
        )
    )
    guard = None
    try:
        robot.connect()  # the node's parameters decide the robot's and the mission's settings
        cfg = resolve_mission(args, robot)
        if cfg.segmentation.kind == "oracle" and not robot.config.labels_topic:
            robot.config = dataclasses.replace(robot.config, labels_topic=LABELS_TOPIC)
        if args.stop_guard:
            try:
                guard = StopGuardProcess.start(
                    robot.cmd_vel_topic,
                    twist_stamped=robot.config.twist_stamped,
                    timeout_s=guard_timeout,
                    frame_id=robot.config.base_frame,
                    domain_id=args.domain_id,
                )
            except RuntimeError as exc:
                raise Ros2SetupError(f"{exc} (--no-stop-guard runs without it)") from None
        load_tree(cfg.tree)  # bad input fails before the robot is waited for
        robot.setup()  # no data: one line naming the silent topics, before a run folder exists
        with inspection_outputs(robot):
            summary = run_mission(cfg, robot_factory=lambda _cfg: (robot, None))
    finally:
        robot.close()
        if guard is not None:
            guard.stop()
    return exit_code(summary)
