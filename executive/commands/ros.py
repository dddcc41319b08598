"""``bridge-inspect ros``: the ROS 2 side.

``ros sim --world W`` runs the simulator as a stand-in TurtleBot3 + RealSense over DDS;
``ros executive`` runs the mission against whatever robot answers on the topics (the same as
``run --robot ros2``, with the driver's options). Both keep DDS on this host unless
``ROS_AUTOMATIC_DISCOVERY_RANGE`` says otherwise.
"""

from __future__ import annotations

import argparse
import contextlib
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
    sub = p.add_subparsers(dest="ros_command", metavar="{sim,executive}", required=True)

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
    s.add_argument("--out", type=Path, default=None, help="write bridge_summary.json here")
    _common(s)
    s.set_defaults(func=handle_sim)

    e = sub.add_parser("executive", help="run the mission against the ROS 2 topics")
    e.add_argument("--tree", default="inspect_columns", help="tree file or shipped tree name")
    e.add_argument("--out", type=Path, default=None, help="output folder (default: out/ros)")
    e.add_argument("--seed", type=int, default=0, help="seed recorded in the summary")
    e.add_argument("--standoff", type=float, default=1.0, metavar="M", help="face stand-off (m)")
    e.add_argument(
        "--max-sim-time", type=float, default=1800.0, metavar="S", help="end after S robot seconds"
    )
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
        choices=("model", "oracle"),
        default="model",
        help="the shipped model, or the labels `ros sim` publishes (simulation only)",
    )
    e.add_argument("--rrd", metavar="FILE", default=None, help="record the live view to .rrd")
    e.add_argument("--quiet", action="store_true", help="no progress lines")
    _common(e)
    e.set_defaults(func=handle_executive)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: the environment's)"
    )
    p.add_argument(
        "--twist",
        action="store_true",
        help="/cmd_vel as geometry_msgs/Twist instead of TwistStamped",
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
    from sim.robot import SimRobot
    from sim.world import load_world

    check_domain_id(args.domain_id)
    if args.rtf < 0:
        raise ValueError(f"--rtf {args.rtf}: must be >= 0")
    width, height = _resolution(args.resolution)
    world = load_world(args.world)
    faults = resolve_faults(world, args.faults)
    world = apply_to_world(world, faults)
    sim = SimRobot(world, seed=args.seed, width=width, height=height)
    robot = wrap_with_faults(sim, faults, seed=args.seed)
    cfg = BridgeConfig(
        rtf=args.rtf,
        twist_stamped=not args.twist,
        cmd_timeout_s=args.cmd_timeout,
        duration_s=args.duration,
        domain_id=args.domain_id,
        step_s=1.0 / world.camera.rate_hz,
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


def handle_executive(args: argparse.Namespace) -> int:
    from executive.runner import MissionConfig, exit_code, run_mission
    from robots.ros2 import check_domain_id
    from robots.ros2.driver import Ros2Config, Ros2Robot
    from robots.ros2.sim_bridge import LABELS_TOPIC
    from robots.spec import TurtleBot3Spec

    check_domain_id(args.domain_id)
    if args.watchdog <= 0:
        raise ValueError(f"--watchdog {args.watchdog}: must be > 0")
    spec = TurtleBot3Spec.by_name(args.model)
    if args.resume is not None and args.out is not None and args.out != args.resume:
        raise ValueError("--resume DIR continues DIR: leave out --out or give the same folder")
    out = args.resume or args.out or Path("out/ros")
    robot = Ros2Robot(
        Ros2Config(
            twist_stamped=not args.twist,
            watchdog_timeout_s=args.watchdog,
            use_sim_time=args.use_sim_time,
            setup_timeout_s=args.setup_timeout,
            domain_id=args.domain_id,
            spec=spec,
            labels_topic=LABELS_TOPIC if args.segmenter == "oracle" else None,
        )
    )
    cfg = MissionConfig(
        tree=args.tree,
        robot="ros2",
        out=out,
        seed=args.seed,
        standoff_m=args.standoff,
        max_sim_time_s=args.max_sim_time,
        viz="rrd" if args.rrd else "off",
        rrd_path=args.rrd,
        resume=args.resume is not None,
        segmenter=args.segmenter,
        progress=not args.quiet,
    )
    with inspection_outputs(robot):
        summary = run_mission(cfg, robot_factory=lambda _cfg: (robot, None))
    return exit_code(summary)
