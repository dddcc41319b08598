"""SLAM on real Kinect data: ours against Open3D's frame-to-frame RGB-D odometry, same frames.

    .venv/bin/python -m benchmarks.slam_real --data DIR [--pair DIR] [--sim DIR | --record-sim]
        [--sweep] [--out docs/results/slam_real]

``--data`` is a TUM RGB-D folder with ground truth (the TUM fr1/rpy sequence: a hand-held
Kinect v1 rolling, pitching and yawing over a desk; any TUM RGB-D folder). Rows: ours with the
generic settings and with ``--sensor kinect_v1`` (``SlamParams.kinect_v1``), both inline BA
(reproducible: each is run twice and the two trajectories compared), and Open3D's
``compute_rgbd_odometry`` chained frame to frame, with its documented default (the hybrid
Jacobian; the ratio is against it) and its better colour-only Jacobian. The Kinect row is also
run with ``offline.refine_trajectory`` (each frame solved again against the final map). ATE is
the TUM benchmark's (positions, rigidly aligned). ``--pair`` is a two-frame TUM folder (the fr1/xyz pair): relative
pose error against its ground truth. ``--sim`` (or ``--record-sim``: 10 s of viaduct_6 at
320x240 with ``bridge-inspect sim record`` into ``out/slam_real_sim``) gives the same figures on
a simulated recording. ``--sweep`` adds the Kinect settings' sweep (rolling shutter x virtual
baseline). Writes ``OUT.json`` and ``OUT.md`` with the command, commit and machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from core.camera import CameraIntrinsics, RgbdFrame
from executive.io import tum
from executive.io.provenance import git_commit
from perception.slam import Slam, SlamParams, TrackingState
from perception.slam.geometry import inv, pose_delta
from perception.slam.metrics import ate
from perception.slam.offline import central_twists, refine_trajectory

ROOT = Path(__file__).resolve().parents[1]

GENERIC = replace(SlamParams(), ba_async=False)
KINECT = replace(SlamParams.kinect_v1(), ba_async=False)


def load(folder: Path) -> tuple[list[RgbdFrame], CameraIntrinsics]:
    K = tum.read_camera_yaml(folder)
    if K is None:
        raise tum.DatasetError(f"{folder / 'camera.yaml'}: missing")
    return [tum.read_frame(e, K) for e in tum.list_folder(folder)], K


def run_ours(
    frames: list[RgbdFrame],
    K: CameraIntrinsics,
    params: SlamParams,
    passes: int = 2,
    refine: bool = False,
) -> dict:
    """Inline BA; a second pass with each frame's velocity from the first's poses where the
    timing compensation applies (what ``bridge-inspect slam`` does); with ``refine`` each
    frame that is not a keyframe solved again against the final map (``refine_trajectory``,
    with the velocities of the last pass's poses). ``ms``: all passes and the refinement."""
    timed = params.motion_compensation and (
        params.rolling_shutter_s != 0.0 or any(f.depth_t not in (None, f.t) for f in frames)
    )
    twists: list = [None] * len(frames)
    ms = np.zeros(len(frames))
    for _ in range(passes if timed else 1):
        slam = Slam(K, params)
        states = []
        for i, (f, w) in enumerate(zip(frames, twists)):
            a = time.perf_counter()
            states.append(slam.track(f, twist=w).state)
            ms[i] += (time.perf_counter() - a) * 1e3
        slam.finish()
        stamps, poses = slam.trajectory()
        slam.close()
        twists = central_twists(stamps, poses, np.array([f.t for f in frames]))
    if refine:
        a = time.perf_counter()
        poses, _ = refine_trajectory(slam, frames, stamps, poses, twists if timed else None)
        ms += (time.perf_counter() - a) * 1e3 / len(frames)
    tracked = sum(s is TrackingState.OK for s in states)
    return {"stamps": stamps, "poses": poses, "ms": ms, "tracked": tracked}


def run_open3d(frames: list[RgbdFrame], K: CameraIntrinsics, term: str = "hybrid") -> dict:
    """Open3D's ``compute_rgbd_odometry`` (default options), frame to frame, with the hybrid
    (photometric + depth) Jacobian of its documentation's example or the colour-only one
    (``term="color"``), the better of the two on a hand-held Kinect."""
    import open3d as o3d

    intr = o3d.camera.PinholeCameraIntrinsic(K.width, K.height, K.fx, K.fy, K.cx, K.cy)
    option = o3d.pipelines.odometry.OdometryOption()
    jac = (
        o3d.pipelines.odometry.RGBDOdometryJacobianFromColorTerm()
        if term == "color"
        else o3d.pipelines.odometry.RGBDOdometryJacobianFromHybridTerm()
    )
    image: Any = o3d.geometry.Image

    def rgbd(f: RgbdFrame) -> Any:
        return o3d.geometry.RGBDImage.create_from_color_and_depth(
            image(np.ascontiguousarray(f.rgb)),
            image(np.ascontiguousarray(f.depth_m)),
            depth_scale=1.0,
            depth_trunc=8.0,
            convert_rgb_to_intensity=True,
        )

    T = np.eye(4)
    poses, ms, ok_count, prev = [], [], 0, None
    for f in frames:
        a = time.perf_counter()
        cur = rgbd(f)
        if prev is not None:
            # source = current, target = previous: the result maps current-camera points
            ok, trans, _ = o3d.pipelines.odometry.compute_rgbd_odometry(
                cur, prev, intr, np.eye(4), jac, option
            )
            if ok:
                T = T @ trans
                ok_count += 1
        poses.append(T.copy())
        ms.append((time.perf_counter() - a) * 1e3)
        prev = cur
    return {
        "stamps": np.array([f.t for f in frames]),
        "poses": np.array(poses),
        "ms": np.array(ms),
        "tracked": 1 + ok_count,
    }


def row(name: str, res: dict, n: int, gt: tuple[np.ndarray, np.ndarray]) -> dict:
    a = ate(res["stamps"], res["poses"], *gt)
    return {
        "name": name,
        "ate_rmse_m": a.rmse,
        "ate_median_m": a.median,
        "ate_max_m": a.max,
        "ate_n": a.n,
        "frames": n,
        "tracked": int(res["tracked"]),
        "ms_per_frame_median": float(np.median(res["ms"])),
    }


HYBRID = "Open3D RGB-D odometry (hybrid, frame to frame)"
COLOR = "Open3D RGB-D odometry (colour term, frame to frame)"


def sequence(folder: Path, kinect: bool, sweep: bool = False, progress: Any = None) -> dict:
    """Ours (with ``kinect``: the Kinect settings with the final map's refinement and without,
    then the generic settings) twice each, Open3D once per Jacobian (``peers``). The ratio is
    the first of ours (``best``) against Open3D's documented default (hybrid);
    ``ratio_to_open3d_color`` against its colour term.
    ``progress(out)`` is called after every row (the report so far is written: on a loaded
    machine the run can outlast the time it was given)."""
    frames, K = load(folder)
    gt = tum.read_trajectory(folder / "groundtruth.txt")
    out: dict[str, Any] = {"folder": folder.name, "frames": len(frames), "rows": []}
    done = progress or (lambda _: None)
    # the row the ratio is of first (the run may be cut short on a loaded machine)
    configs = [("ours (generic)", GENERIC, False)]
    if kinect:
        configs = [
            ("ours (kinect_v1, refined on the final map)", KINECT, True),
            ("ours (kinect_v1)", KINECT, False),
            *configs,
        ]
    out["best"] = configs[0][0]
    for name, params, refine in configs:
        first = run_ours(frames, K, params, refine=refine)
        second = run_ours(frames, K, params, refine=refine)
        r = row(name, first, len(frames), gt)
        r["reproducible"] = bool(
            np.array_equal(first["stamps"], second["stamps"])
            and np.array_equal(first["poses"], second["poses"])
        )
        out["rows"].append(r)
        done(out)
        if len(out["rows"]) == 1:
            for peer_name, term in ((HYBRID, "hybrid"), (COLOR, "color")):
                peer = row(peer_name, run_open3d(frames, K, term), len(frames), gt)
                out.setdefault("peers", []).append(peer)
                done(out)
            best = out["rows"][0]["ate_rmse_m"]
            out["ratio_to_open3d"] = best / out["peers"][0]["ate_rmse_m"]
            out["ratio_to_open3d_color"] = best / out["peers"][1]["ate_rmse_m"]
            done(out)
    if sweep:
        ng = (len(frames), gt)
        out["sweep"] = []
        for rs in (0.0, 0.01, 0.02, 0.03):
            for vb in (0.1, 0.2, 0.5):
                p = replace(GENERIC, rolling_shutter_s=rs, virtual_baseline_m=vb)
                r = row("sweep", run_ours(frames, K, p), len(frames), gt)
                out["sweep"].append({"rolling_shutter_s": rs, "virtual_baseline_m": vb, **r})
        p = replace(KINECT, motion_compensation=False)
        r = row("kinect_v1 without motion compensation", run_ours(frames, K, p), len(frames), gt)
        out["no_compensation"] = r
        r = row("kinect_v1, one pass", run_ours(frames, K, KINECT, passes=1), len(frames), gt)
        out["one_pass"] = r
        undist = [replace(f, intrinsics=K.pinhole()) for f in frames]
        r = row(
            "kinect_v1, distortion ignored", run_ours(undist, K.pinhole(), KINECT), len(frames), gt
        )
        out["no_distortion"] = r
        # how much the figure rests on the keypoint budget: the same settings, half as many more
        p = replace(KINECT, n_features=1500)
        r = row("kinect_v1 refined, 1500 keypoints", run_ours(frames, K, p, refine=True), *ng)
        out["n_features_1500"] = r
        r = row(
            "kinect_v1 refined, 800 keypoints",
            run_ours(frames, K, replace(KINECT, n_features=800), refine=True),
            *ng,
        )
        out["n_features_800"] = r
    return out


def pair(folder: Path) -> dict:
    frames, K = load(folder)
    gt_t, gt = tum.read_trajectory(folder / "groundtruth.txt")
    true_rel = inv(gt[0]) @ gt[1]
    out: dict[str, dict[str, float] | None] = {}
    for name, res in (
        ("ours (generic)", run_ours(frames, K, GENERIC)),
        ("ours (kinect_v1)", run_ours(frames, K, KINECT, refine=True)),
        ("Open3D (hybrid)", run_open3d(frames, K)),
        ("Open3D (colour term)", run_open3d(frames, K, "color")),
    ):
        P = res["poses"]
        if len(P) < 2:
            out[name] = None
            continue
        d_t, d_r = pose_delta(true_rel, inv(P[0]) @ P[1])
        out[name] = {"rel_trans_cm": 100 * d_t, "rel_rot_deg": float(np.degrees(d_r))}
    return out


def record_sim(cache: Path) -> Path:
    folder = cache / "viaduct_6_320x240_10s"
    if not (folder / "rgb.txt").is_file():
        cmd = [sys.executable, "-m", "executive.cli", "sim", "record", "--world", "viaduct_6"]
        cmd += ["--out", str(folder), "--path", "auto", "--frames", "300"]
        cmd += ["--width", "320", "--height", "240"]
        subprocess.run(cmd, check=True, cwd=ROOT)
    return folder


def _cm(x: float) -> str:
    return f"{100 * x:.2f} cm"


def markdown(report: dict) -> str:
    lines = [
        "# Results: SLAM on real RGB-D data",
        "",
        "Generated by `benchmarks/slam_real.py`; how the SLAM works: [../slam.md](../slam.md).",
        "",
        f"- command: `{report['command']}`",
        f"- commit: `{report['commit']}`",
        f"- machine: {report['machine']['platform']}, {report['machine']['cpus']} CPUs, "
        f"load average {report['machine']['load_average'][0]:.1f} at the start (ms figures "
        "are not clean on a loaded machine)",
        f"- wall time: {report['wall_s']:.0f} s",
        "",
    ]
    for key, title in (("real", "Real: Kinect v1"), ("sim", "Simulated: viaduct_6 recording")):
        seq = report.get(key)
        if seq is None:
            continue
        lines += [
            f"## {title} (`{seq['folder']}`, {seq['frames']} frames)",
            "",
            "| | ATE RMSE | ATE median | ATE max | tracked | ms/frame median (all passes) | same trajectory twice |",
            "|---|---|---|---|---|---|---|",
        ]
        for r in seq["rows"] + seq.get("peers", []):
            same = {True: "yes", False: "**no**"}.get(r.get("reproducible"), "–")
            lines.append(
                f"| {r['name']} | {_cm(r['ate_rmse_m'])} | {_cm(r['ate_median_m'])} | "
                f"{_cm(r['ate_max_m'])} | {r['tracked']}/{r['frames']} | "
                f"{r['ms_per_frame_median']:.1f} | {same} |"
            )
        if "ratio_to_open3d" not in seq:
            lines += ["", "**Run incomplete**: the rows above are those it finished.", ""]
            continue
        lines += [
            "",
            f"Ours ({seq['best']}) against Open3D (ATE RMSE ratio): hybrid, its "
            f"documented default **{seq['ratio_to_open3d']:.3f}**; colour term "
            f"{seq['ratio_to_open3d_color']:.3f}. ATE: TUM's (each estimate with its nearest "
            "ground-truth stamp within 20 ms, positions aligned by one rigid Umeyama fit), the "
            "same for every row.",
            "",
        ]
        if "sweep" in seq:
            lines += [
                "Kinect settings, swept on these frames (ATE RMSE): rolling shutter readout "
                "(rows) x virtual baseline (columns).",
                "",
                "| readout | 0.1 m | 0.2 m | 0.5 m |",
                "|---|---|---|---|",
            ]
            for rs in sorted({s["rolling_shutter_s"] for s in seq["sweep"]}):
                cells = [_cm(s["ate_rmse_m"]) for s in seq["sweep"] if s["rolling_shutter_s"] == rs]
                lines.append(f"| {1000 * rs:.0f} ms | " + " | ".join(cells) + " |")
            lines += [
                "",
                f"kinect_v1 in one pass (the velocity from the frames before only, as live): "
                f"{_cm(seq['one_pass']['ate_rmse_m'])}; without the depth-time and "
                f"rolling-shutter compensation: {_cm(seq['no_compensation']['ate_rmse_m'])}; "
                f"with the lens distortion ignored: {_cm(seq['no_distortion']['ate_rmse_m'])}. "
                "The refined kinect_v1 row with 800 / 1500 ORB keypoints per frame instead of "
                f"1000: {_cm(seq['n_features_800']['ate_rmse_m'])} / "
                f"{_cm(seq['n_features_1500']['ate_rmse_m'])}.",
                "",
            ]
    if report.get("pair"):
        lines += [
            "## Real: two-frame relative pose (`" + report["pair_folder"] + "`)",
            "",
            "| | translation error | rotation error |",
            "|---|---|---|",
        ]
        for name, r in report["pair"].items():
            cell = (
                "lost" if r is None else f"{r['rel_trans_cm']:.2f} cm | {r['rel_rot_deg']:.3f} deg"
            )
            lines.append(f"| {name} | {cell} |")
        lines.append("")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True, help="TUM RGB-D folder with ground truth")
    ap.add_argument("--pair", type=Path, default=None, help="two-frame TUM folder (fr1/xyz pair)")
    ap.add_argument("--sim", type=Path, default=None, help="a simulated TUM recording")
    ap.add_argument("--record-sim", action="store_true", help="record 10 s of viaduct_6 for --sim")
    ap.add_argument("--sweep", action="store_true", help="sweep the Kinect settings too")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "results" / "slam_real")
    args = ap.parse_args()
    t0 = time.perf_counter()
    # folders by name only: where the data lies on this machine is nobody's business
    shown = [f"<{Path(a).name}>" if Path(a).exists() else a for a in sys.argv[1:]]
    report: dict[str, Any] = {
        "command": " ".join([".venv/bin/python -m benchmarks.slam_real", *shown]),
        "commit": git_commit(short=True) or "unknown",
        "machine": {
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "load_average": list(os.getloadavg()),
        },
    }

    def save(seq: dict | None = None, key: str = "real") -> None:
        if seq is not None:
            report[key] = seq
        report["wall_s"] = time.perf_counter() - t0
        args.out.parent.mkdir(parents=True, exist_ok=True)
        tum.write_text_atomic(args.out.with_suffix(".json"), json.dumps(report, indent=2) + "\n")
        tum.write_text_atomic(args.out.with_suffix(".md"), markdown(report))

    if args.pair is not None:  # first: the held-out check, and quick
        print(f"pair {args.pair.name} ...", flush=True)
        report["pair"], report["pair_folder"] = pair(args.pair), args.pair.name
    print(f"real sequence {args.data.name} ...", flush=True)
    report["real"] = sequence(args.data, kinect=True, sweep=args.sweep, progress=save)
    sim = record_sim(ROOT / "out" / "slam_real_sim") if args.record_sim else args.sim
    if sim is not None:
        print(f"simulated {sim.name} ...", flush=True)
        report["sim"] = sequence(sim, kinect=False, progress=lambda seq: save(seq, "sim"))
    save()
    print(markdown(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
