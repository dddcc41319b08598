"""``bridge-inspect report RUN_DIR``: rebuild a run folder's ``report.html``, its per-face mosaic
sheets (``mosaics/``) and thumbnails (``thumbs/``) from what the mission left there
(docs/report.md). Nothing the mission wrote is changed; the report files are replaced
atomically."""

from __future__ import annotations

import argparse
import math
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "report", help="rebuild a run folder's report.html, mosaics and thumbnails"
    )
    p.add_argument("run_dir", type=Path, help="a mission output folder (bridge-inspect run --out)")
    p.add_argument(
        "--heading-deg",
        type=float,
        default=None,
        metavar="DEG",
        help="compass bearing of the robot's start heading (map +x), degrees clockwise from "
        "north; faces are named N/E/S/W from it (default: the start heading is north)",
    )
    p.add_argument(
        "--column-ids",
        default=None,
        metavar="ID=NAME,...",
        help="the bridge's own column ids for mission ids, e.g. 1=P3,2=P4 (sim: the world's)",
    )
    p.add_argument(
        "--soffit-m",
        type=float,
        default=None,
        metavar="M",
        help="deck soffit height above the floor: the face height where the map has none",
    )
    p.add_argument("--no-mosaics", action="store_true", help="skip the mosaic sheets (faster)")
    p.set_defaults(func=_report)


def _report(args: argparse.Namespace) -> int:
    from executive.report.inspection import parse_column_names
    from executive.report.page import write_report

    d: Path = args.run_dir
    if not d.is_dir():
        raise NotADirectoryError(f"{d}: not a run folder")
    if not (d / "summary.json").exists():
        raise FileNotFoundError(f"{d / 'summary.json'}: no summary.json (not a run folder?)")
    for name in ("heading_deg", "soffit_m"):
        v = getattr(args, name)
        if v is not None and not math.isfinite(v):
            raise ValueError(f"--{name.replace('_', '-')}: {v} is not a finite number")
    if args.soffit_m is not None and args.soffit_m <= 0:
        raise ValueError(f"--soffit-m: {args.soffit_m} must be positive")
    names = parse_column_names(args.column_ids) if args.column_ids else None
    path = write_report(
        d,
        heading_deg=args.heading_deg,
        column_names=names,
        soffit_m=args.soffit_m,
        mosaics=not args.no_mosaics,
    )
    print(path)
    return 0
