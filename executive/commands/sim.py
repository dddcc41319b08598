"""``bridge-inspect sim``: record TUM sequences in the simulator, and view world files."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("sim", help="simulator tools: record sequences, view worlds")
    sub = p.add_subparsers(dest="sim_command", metavar="SIM_COMMAND")
    sub.required = True

    rec = sub.add_parser("record", help="drive a path and write a TUM RGB-D folder with labels")
    rec.add_argument("--world", required=True, help="world file or shipped name (viaduct_6 ...)")
    rec.add_argument("--out", required=True, type=Path, help="output folder (TUM layout)")
    rec.add_argument(
        "--frames", type=int, default=None, help="stop after N frames (default: path end)"
    )
    rec.add_argument(
        "--path", default="auto", help="'auto' (survey of every column) or a waypoint file"
    )
    rec.add_argument("--width", type=int, default=None, help="image width (default: world camera)")
    rec.add_argument(
        "--height", type=int, default=None, help="image height (default: world camera)"
    )
    rec.add_argument(
        "--rate", type=float, default=None, help="frames per second recorded (default: camera rate)"
    )
    rec.add_argument("--seed", type=int, default=0, help="simulation seed (odometry, noise)")
    rec.add_argument(
        "--standoff", type=float, default=1.5, help="auto path stand-off from faces, m"
    )
    rec.add_argument(
        "--depth-noise", type=float, default=0.0, help="depth sigma per m^2 (0 = exact)"
    )
    rec.set_defaults(func=_record)

    view = sub.add_parser("view", help="top-down plan plus one camera view of a world, as PNG")
    view.add_argument("--world", required=True, help="world file or shipped name")
    view.add_argument("--out", required=True, type=Path, help="PNG to write")
    view.add_argument("--standoff", type=float, default=1.5, help="stand-off of the goals drawn, m")
    view.set_defaults(func=_view)

    gen = sub.add_parser(
        "generate",
        help="draw a valid world from documented ranges, faces labelled reachable or not",
        description="Ranges and reachability labels: docs/generated-worlds.md.",
    )
    gen.add_argument("--seed", type=int, required=True, help="the same seed, the same world")
    gen.add_argument("--out", required=True, type=Path, help="world file to write (.yaml)")
    gen.add_argument("--robot", choices=("burger", "waffle_pi"), default=None, help="fix the robot")
    gen.add_argument("--standoff", type=float, default=None, help="fix the stand-off, m")
    gen.add_argument("--lab", action="store_true", help="1/3-scale laboratory specimen ranges")
    gen.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    gen.set_defaults(func=_generate)


def _record(args: argparse.Namespace) -> int:
    from executive.io.tum import TumWriter, write_text_atomic
    from sim.robot import SimParams, SimRobot
    from sim.survey import PathFollower, auto_survey_path, load_path_file
    from sim.world import load_world

    if args.frames is not None and args.frames < 1:
        raise ValueError(f"--frames must be >= 1, got {args.frames}")
    for name in ("width", "height"):
        value = getattr(args, name)
        if value is not None and not 16 <= value <= 4096:
            raise ValueError(f"--{name} must be between 16 and 4096, got {value}")
    world = load_world(args.world)
    waypoints = (
        auto_survey_path(world, args.standoff) if args.path == "auto" else load_path_file(args.path)
    )
    cam_hz = world.camera.rate_hz
    rate = args.rate if args.rate is not None else cam_hz
    if not 0 < rate <= cam_hz:
        raise ValueError(f"--rate must be in (0, {cam_hz:g}] (the camera rate), got {rate:g}")
    width, height = args.width, args.height
    if (width is None) != (height is None):
        c = world.camera
        width = width or round(height * c.width / c.height)
        height = height or round(width * c.height / c.width)
    robot = SimRobot(
        world,
        seed=args.seed,
        width=width,
        height=height,
        options=SimParams(depth_noise_per_m2=args.depth_noise),
    )
    follower = PathFollower(waypoints)
    dt = 1.0 / rate
    limit = args.frames if args.frames is not None else 200_000
    tail = int(rate)  # one more second of frames after the path ends
    try:
        with TumWriter(args.out, robot.intrinsics) as writer:
            while writer.count < limit:
                frame = robot.get_frame()
                if frame is not None:
                    writer.write(frame, robot.last_frame_T_world_cam())
                if follower.done:
                    tail -= 1
                    if tail <= 0 and args.frames is None:
                        break
                v, w = follower.command(robot.ground_truth_pose())
                robot.drive(v, w)
                robot.step(dt)
        s = robot.start_pose_world
        meta = (
            f"world: {world.name}\nworld_file: {world.path}\nseed: {args.seed}\n"
            f"frames: {writer.count}\nsim_time_s: {robot.now():.3f}\n"
            f"start_pose_world: [{s.x:.6f}, {s.y:.6f}, {s.yaw:.6f}]\n"
            f"collisions: {robot.collisions()}\nwaypoints_done: {follower.index}/{len(waypoints)}\n"
        )
        write_text_atomic(Path(args.out) / "recording.yaml", meta)
    finally:
        robot.close()
    print(
        f"wrote {writer.count} frames ({robot.now():.1f} s of sim time) to {args.out}, "
        f"{follower.index}/{len(waypoints)} waypoints, {robot.collisions()} collisions"
    )
    return 0


def _view(args: argparse.Namespace) -> int:
    import cv2

    from sim.view import render_view
    from sim.world import load_world

    world = load_world(args.world)
    img = render_view(world, standoff_m=args.standoff)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(args.out), cv2.cvtColor(img, cv2.COLOR_RGB2BGR)):
        raise ValueError(f"{args.out}: could not write the PNG (is the suffix .png?)")
    print(f"wrote {args.out} ({img.shape[1]}x{img.shape[0]})")
    return 0


def _generate(args: argparse.Namespace) -> int:
    from executive.io.atomic import write_text_atomic
    from sim.generate import generate_world, world_yaml

    if args.out.exists() and not args.force:
        raise ValueError(f"{args.out}: exists (use --force to overwrite it)")
    data = generate_world(args.seed, lab=args.lab, robot=args.robot, standoff_m=args.standoff)
    flags = [f"--seed {args.seed}"] + (["--lab"] if args.lab else [])
    flags += [f"--robot {args.robot}"] if args.robot else []
    flags += [f"--standoff {args.standoff:g}"] if args.standoff is not None else []
    header = f"Generated by: bridge-inspect sim generate {' '.join(flags)}"
    write_text_atomic(args.out, world_yaml(data, header))
    r = data["reachability"]
    print(
        f"wrote {args.out}: {len(data['bridge']['columns'])} columns, {r['robot']} at "
        f"{r['standoff_m']:g} m, {r['reachable_faces']}/{r['faces']} faces reachable"
    )
    return 0
