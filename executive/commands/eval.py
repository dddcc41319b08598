"""``bridge-inspect eval``: N missions per world, scored as the paper's Tables 1-5."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path
from typing import Any


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "eval",
        help="run N missions per world in parallel and score them (the paper's Tables 1-5)",
        description=(
            "Runs --attempts missions per world with seeds SEED+1 .. SEED+N, each into "
            "OUT/runs/<world>/attempt-<k>/, then writes OUT/results.json and OUT/results.md."
        ),
    )
    p.add_argument("--worlds", nargs="+", default=None, help="world names or files (viaduct_6 ...)")
    p.add_argument("--attempts", type=int, default=5, help="missions per world (default 5)")
    p.add_argument("--jobs", type=int, default=1, help="parallel mission processes (default 1)")
    p.add_argument("--tree", default=None, help="mission tree XML (default: the runner's)")
    p.add_argument("--out", type=Path, default=Path("out/eval"), help="output folder")
    p.add_argument("--lab", action="store_true", help="laboratory tolerances 12.5 / 25 cm")
    p.add_argument(
        "--ray",
        metavar="ADDRESS",
        default=None,
        help="run attempts on this Ray cluster: HOST:PORT as 'ray start --head' prints it, "
        "'auto', 'ray://HOST:10001', or 'local' (a private instance of --jobs CPUs)",
    )
    p.add_argument("--seed", type=int, default=0, help="base seed: attempt k uses SEED+k")
    p.add_argument(
        "--config",
        type=Path,
        metavar="FILE",
        default=None,
        help="YAML file of mission configuration keys for every attempt (as run --config)",
    )
    p.add_argument(
        "--set",
        dest="options",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="mission configuration key for every attempt (repeatable), e.g. slam.compass=false "
        "or max_sim_time_s=900 (bridge-inspect run --list-keys names them)",
    )
    p.add_argument(
        "--rescore",
        action="store_true",
        help="do not run missions; score the runs already under OUT/runs",
    )
    p.add_argument(
        "--skip-done",
        action="store_true",
        help="keep attempts that already finished under OUT and run only the rest",
    )
    p.add_argument(
        "--publish",
        type=Path,
        metavar="RESULTS_JSON",
        default=None,
        help="only write docs/results/evaluation.md and .json from this results.json",
    )
    p.set_defaults(func=_eval)


def parse_options(items: list[str], config: Path | None = None) -> dict[str, Any]:
    """``--config FILE`` and ``KEY=VALUE`` strings to configuration keys with values parsed by
    the key's type (``executive.config``; one line naming a bad key or value). Paths and tuples
    come back as plain JSON values, so a campaign's records stay JSON."""
    from executive import config as C

    typed = C.load_file(config) if config is not None else {}
    typed.update(C.parse_set(items))
    return {key: C.plain(value) for key, value in typed.items()}


def command_line(args: argparse.Namespace) -> str:
    """The command that reproduces this campaign, for results.md and docs/results/."""
    parts = ["bridge-inspect", "eval", "--worlds", *args.worlds]
    if not args.rescore:
        parts += ["--attempts", str(args.attempts), "--jobs", str(args.jobs)]
    parts += ["--out", str(args.out)]
    if args.tree:
        parts += ["--tree", args.tree]
    if args.lab:
        parts.append("--lab")
    if args.ray:
        parts += ["--ray", args.ray]
    if args.seed:
        parts += ["--seed", str(args.seed)]
    if args.config is not None:
        parts += ["--config", str(args.config)]
    for item in args.options:
        parts += ["--set", item]
    if args.rescore:
        parts.append("--rescore")
    if args.skip_done:
        parts.append("--skip-done")
    return " ".join(shlex.quote(p) for p in parts)


def _check_mission_options(config: Any) -> None:
    """Build the first attempt's configuration now, so a bad combination of keys fails before
    any mission."""
    from executive.config import build
    from executive.evaluation.evaluate import mission_kwargs, plan_attempts

    mission = build(mission_kwargs(plan_attempts(config)[0]), source="--set")
    seg = mission.segmentation
    if seg.kind == "model":  # a missing model would crash every attempt alike
        from perception.segmentation.segmenter import make_segmenter

        make_segmenter("model", model_path=seg.model_path)


def _eval(args: argparse.Namespace) -> int:
    if args.publish is not None:
        from executive.evaluation.report import publish

        if not args.publish.is_file():
            raise FileNotFoundError(f"{args.publish}: no such results.json")
        md, js = publish(args.publish)
        print(f"wrote {md} and {js} from {args.publish}")
        return 0
    if not args.worlds:
        raise ValueError("--worlds: name at least one world (e.g. --worlds viaduct_6)")
    if args.jobs < 1:
        raise ValueError(f"--jobs {args.jobs}: need at least 1")
    from executive.evaluation.evaluate import EvalConfig, evaluate

    config = EvalConfig(
        worlds=tuple(args.worlds),
        attempts=args.attempts,
        out=args.out,
        jobs=args.jobs,
        tree=args.tree,
        lab=args.lab,
        ray_address=args.ray,
        base_seed=args.seed,
        options=parse_options(args.options, args.config),
        skip_done=args.skip_done,
    )
    for world in config.worlds:  # fail on a bad world name before any mission starts
        from sim.world import load_world

        load_world(world)
    if not args.rescore:  # on Ray too: every node runs the same checkout
        _check_mission_options(config)
    results = evaluate(config, run=not args.rescore, command=command_line(args))
    for name, w in results["worlds"].items():
        lo = ", ".join(f"{100 * r:.0f}" for r in w["table5"]["low"])
        hi = ", ".join(f"{100 * r:.0f}" for r in w["table5"]["high"])
        print(f"{name}: Table 5 low [{lo}] %, high [{hi}] % ({w['finished']}/{w['attempts']} runs)")
    print(f"wrote {args.out / 'results.json'} and {args.out / 'results.md'}")
    if results["campaign"].get("interrupted"):
        print("interrupted: the attempts that finished are scored", file=sys.stderr)
        return 130
    crashed = results["campaign"]["crashed"]
    return (
        1
        if crashed and len(crashed) == sum(w["attempts"] for w in results["worlds"].values())
        else 0
    )
