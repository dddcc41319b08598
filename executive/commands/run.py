"""``bridge-inspect run``: one inspection mission (default: inspect_columns.xml on viaduct_6 in
the simulator, headless), with progress lines and the report path at the end."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "run",
        help="run an inspection mission (sim or ROS 2) and write images, captures and a report",
        description="Run a mission tree (BehaviorTree.CPP v4 XML) and collect images of every column face.",
    )
    p.add_argument(
        "--tree",
        default="inspect_columns",
        help="tree file or shipped tree name (default: inspect_columns)",
    )
    p.add_argument(
        "--world",
        default="viaduct_6",
        help="world file or shipped world name (sim; default: viaduct_6)",
    )
    p.add_argument(
        "--robot", choices=("sim", "ros2"), default="sim", help="robot to drive (default: sim)"
    )
    p.add_argument("--out", type=Path, default=None, help="output folder (default: out/run)")
    p.add_argument("--seed", type=int, default=0, help="simulation seed")
    p.add_argument(
        "--standoff", type=float, default=1.0, metavar="M", help="face stand-off distance in metres"
    )
    p.add_argument(
        "--max-sim-time",
        type=float,
        default=1800.0,
        metavar="S",
        help="end the mission after S seconds of robot time",
    )
    view = p.add_mutually_exclusive_group()
    view.add_argument("--viz", action="store_true", help="serve the live view (rerun web viewer)")
    view.add_argument(
        "--rrd", metavar="FILE", default=None, help="record the live view to a .rrd file"
    )
    p.add_argument(
        "--tree-display",
        action="store_true",
        help="print the behaviour tree (py_trees unicode) each time its state changes",
    )
    p.add_argument(
        "--segmenter",
        choices=("model", "oracle"),
        default="model",
        help="segmentation: the shipped model, or sim ground truth",
    )
    p.add_argument(
        "--resume",
        type=Path,
        default=None,
        metavar="DIR",
        help="continue the interrupted mission in DIR",
    )
    p.add_argument(
        "--resolution",
        default=None,
        metavar="WxH",
        help="camera resolution override (sim), e.g. 320x240",
    )
    p.add_argument(
        "--faults",
        default=None,
        metavar="SPEC",
        help="inject faults (sim), e.g. 'frame_drop=0.2'; see sim.faults",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=handle)


def handle(args: argparse.Namespace) -> int:
    from executive.runner import MissionConfig, exit_code, run_mission

    width = height = None
    if args.resolution:
        try:
            w, h = args.resolution.lower().split("x")
            width, height = int(w), int(h)
        except ValueError:
            raise ValueError(
                f"--resolution {args.resolution}: expected WxH, e.g. 320x240"
            ) from None
    if args.resume is not None and args.out is not None and args.out != args.resume:
        raise ValueError("--resume DIR continues DIR: leave out --out or give the same folder")
    out = args.resume or args.out or Path("out/run")
    if args.resume is None:
        out = _fresh_folder(out)
    cfg = MissionConfig(
        tree=args.tree,
        world=args.world,
        robot=args.robot,
        out=out,
        seed=args.seed,
        standoff_m=args.standoff,
        max_sim_time_s=args.max_sim_time,
        viz="serve" if args.viz else ("rrd" if args.rrd else "off"),
        rrd_path=args.rrd,
        tree_display=args.tree_display,
        segmenter=args.segmenter,
        resume=args.resume is not None,
        width=width,
        height=height,
        faults=args.faults,
        progress=not args.quiet,
    )
    summary = run_mission(cfg)
    return exit_code(summary)


def _fresh_folder(out: Path) -> Path:
    """``out`` itself, or ``out-2``, ``out-3`` ... when ``out`` already holds a mission (its images
    are never overwritten; ``--resume`` continues one instead)."""

    def used(p: Path) -> bool:
        return (p / "summary.json").exists() or (p / "captures.jsonl").exists()

    if not used(out):
        return out
    k = 2
    while used(out.with_name(f"{out.name}-{k}")):
        k += 1
    fresh = out.with_name(f"{out.name}-{k}")
    print(f"{out} holds a previous mission; writing to {fresh} (use --resume {out} to continue it)")
    return fresh
