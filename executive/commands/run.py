"""``bridge-inspect run``: one inspection mission (default: inspect_columns.xml on viaduct_6 in
the simulator, headless), with progress lines and the report path at the end.

The mission's settings are one configuration tree (``executive.config``, docs/configuration.md):
``--preset``, then ``--config FILE``, then the shorthand flags (``--world`` ...), then ``--set``,
each over the one before. ``--resume DIR`` starts from ``DIR/config.yaml`` instead and refuses
a setting that contradicts it.
"""

from __future__ import annotations

import argparse
import logging
import re
import sys
from pathlib import Path
from typing import Any

SHORTHANDS = (
    ("tree", "--tree", "tree"),
    ("world", "--world", "world"),
    ("robot", "--robot", "robot.kind"),
    ("seed", "--seed", "seed"),
    ("standoff", "--standoff", "mission.standoff_m"),
    ("max_sim_time", "--max-sim-time", "max_sim_time_s"),
    ("segmenter", "--segmenter", "segmentation.kind"),
    ("faults", "--faults", "robot.faults"),
)
"""(argparse dest, flag, configuration key) of the flags that set one key each."""


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "run",
        help="run an inspection mission (sim or ROS 2) and write images, captures and a report",
        description=(
            "Run a mission tree (BehaviorTree.CPP v4 XML) and collect images of every column "
            "face. Every setting is a key of the configuration (--list-keys prints them with "
            "their defaults); the flags below are shorthands for the common ones."
        ),
    )
    p.add_argument("--tree", metavar="NAME", help="tree file or shipped tree name (key tree)")
    p.add_argument("--world", metavar="NAME", help="world file or shipped world name (key world)")
    p.add_argument("--robot", metavar="KIND", help="sim or ros2 (key robot.kind)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: out/run)")
    p.add_argument("--seed", metavar="N", help="simulation seed (key seed)")
    p.add_argument(
        "--standoff", metavar="M", help="face stand-off distance in metres (key mission.standoff_m)"
    )
    p.add_argument(
        "--max-sim-time",
        metavar="S",
        help="end the mission after S seconds of robot time (key max_sim_time_s)",
    )
    view = p.add_mutually_exclusive_group()
    view.add_argument("--viz", action="store_true", help="serve the live view (rerun web viewer)")
    view.add_argument(
        "--rrd", metavar="FILE", default=None, help="record the live view to a .rrd file"
    )
    p.add_argument(
        "--bag",
        type=Path,
        default=None,
        metavar="FILE.mcap",
        help="record camera, odometry, commands and events as a rosbag2 MCAP file "
        "(docs/record-replay.md)",
    )
    p.add_argument(
        "--tree-display",
        action="store_true",
        help="print the behaviour tree (py_trees unicode) each time its state changes",
    )
    p.add_argument(
        "--segmenter",
        metavar="KIND",
        help="model (the shipped network), oracle (sim ground truth) or none (no labels: "
        "columns from geometry alone) (key segmentation.kind)",
    )
    p.add_argument(
        "--resume",
        type=Path,
        default=None,
        metavar="DIR",
        help="continue the mission in DIR with the configuration in DIR/config.yaml",
    )
    p.add_argument(
        "--resolution",
        default=None,
        metavar="WxH",
        help="camera resolution (sim), e.g. 320x240 (keys robot.width, robot.height)",
    )
    p.add_argument(
        "--faults",
        default=None,
        metavar="SPEC",
        help="inject faults (sim), e.g. 'drop=0.2,noise=0.005'; see sim.faults",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines (key progress)")
    p.add_argument(
        "--preset", metavar="NAME", help="a named set of keys: quick (320x240 camera), lab"
    )
    p.add_argument(
        "--config", type=Path, metavar="FILE", help="YAML file of configuration keys (sections)"
    )
    p.add_argument(
        "--set",
        dest="options",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="set one key, e.g. slam.compass=false (repeatable; --list-keys names them)",
    )
    p.add_argument(
        "--print-config",
        action="store_true",
        help="print the resolved configuration (YAML, as config.yaml) and exit",
    )
    p.add_argument(
        "--list-keys",
        action="store_true",
        help="print every configuration key with its type, default and meaning, and exit",
    )
    p.set_defaults(func=handle)


def _resolution(text: str) -> tuple[int, int]:
    """``WxH`` to pixels, bounded as the configuration bounds them."""
    from executive.config import MAX_SIDE_PX, MIN_SIDE_PX

    m = re.fullmatch(r"\s*([+-]?\d+)\s*[xX]\s*([+-]?\d+)\s*", text)
    if m is None:
        raise ValueError(f"--resolution {text}: expected WxH, e.g. 320x240")
    w, h = int(m.group(1)), int(m.group(2))
    if not (MIN_SIDE_PX <= w <= MAX_SIDE_PX and MIN_SIDE_PX <= h <= MAX_SIDE_PX):
        raise ValueError(
            f"--resolution {text}: width and height must be {MIN_SIDE_PX} to {MAX_SIDE_PX} pixels"
        )
    return w, h


def requested_settings(args: argparse.Namespace) -> list[tuple[str, Any, str]]:
    """``(key, typed value, source)`` of every setting the command line asks for, in the order
    they apply (a later one wins): preset, --config, the shorthand flags, --set."""
    from executive import config as C

    out: list[tuple[str, Any, str]] = []
    if args.preset is not None:
        if args.preset not in C.PRESETS:
            names = ", ".join(C.PRESETS)
            raise ValueError(f"--preset {args.preset}: unknown preset (expected one of {names})")
        source = f"--preset {args.preset}"
        out += [(k, v, source) for k, v in C.typed(C.PRESETS[args.preset], source).items()]
    if args.config is not None:
        source = f"--config {args.config}"
        out += [(k, v, source) for k, v in C.load_file(args.config).items()]
    for dest, flag, key in SHORTHANDS:
        text = getattr(args, dest)
        if text is not None:
            out.append((key, C.check_flag(flag, key, text), f"{flag} {text}"))
    if args.resolution is not None:
        w, h = _resolution(args.resolution)
        source = f"--resolution {args.resolution}"
        out += [("robot.width", w, source), ("robot.height", h, source)]
    if args.viz:
        out.append(("viz.mode", "serve", "--viz"))
    if args.rrd is not None:
        out += [("viz.mode", "rrd", "--rrd"), ("viz.rrd_path", Path(args.rrd), "--rrd")]
    if args.tree_display:
        out.append(("viz.tree_display", True, "--tree-display"))
    if args.quiet:
        out.append(("progress", False, "--quiet"))
    for item in args.options:
        out += [(k, v, f"--set {item}") for k, v in C.parse_set([item]).items()]
    return out


def resolve(args: argparse.Namespace) -> Any:
    """The mission's configuration for these arguments (``--resume``: the folder's, checked)."""
    import dataclasses

    from executive import config as C

    requested = requested_settings(args)
    values = {key: value for key, value, _ in requested}
    sources = {source for _, _, source in requested}
    source = sources.pop() if len(sources) == 1 else "the configuration"
    if args.resume is not None:
        base = C.read_run_config(args.resume)
        C.check_resume(base, requested, args.resume)
    else:
        base = C.MissionConfig()
    cfg = C.apply(base, values, source)
    if args.resume is not None and args.out is not None and args.out != args.resume:
        raise ValueError("--resume DIR continues DIR: leave out --out or give the same folder")
    out = args.resume or args.out or Path("out/run")
    return dataclasses.replace(cfg, out=out, resume=args.resume is not None)


def handle(args: argparse.Namespace) -> int:
    from executive import config as C

    if args.list_keys:
        _list_keys()
        return 0
    cfg = resolve(args)
    if args.bag is not None:  # a bad path fails here, before anything starts
        import dataclasses

        from executive.mission.bag import check_bag_path

        cfg = dataclasses.replace(cfg, bag=check_bag_path(args.bag))
    if args.print_config:
        sys.stdout.write(C.dump_yaml(cfg, C.git_commit()))
        return 0
    from executive.mission.runner import exit_code, run_mission

    if not cfg.resume:
        import dataclasses

        cfg = dataclasses.replace(cfg, out=_fresh_folder(cfg.out))
    summary = run_mission(cfg)
    return exit_code(summary)


def _list_keys() -> None:
    from executive import config as C

    for key, tp, default, doc in C.describe():
        print(f"{key} ({tp}) = {default}")
        if doc:
            print(f"    {doc}")
    print()
    for name, keys in C.PRESETS.items():
        print(f"--preset {name}: " + ", ".join(f"{k}={v}" for k, v in keys.items()))
    print("--resume may change: " + ", ".join(C.RESUME_MAY_CHANGE))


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
    logging.getLogger(__name__).warning(
        "%s holds a previous mission; writing to %s (use --resume %s to continue it)",
        out,
        fresh,
        out,
    )
    return fresh
