"""The report figure: rebuild a run folder's report, open it in headless Chromium, take a
screenshot (the coverage table, the map and the mosaic sheets), and weigh what the page loads.

    python -m benchmarks.report_screenshot RUN_DIR [--window 1400,2000]

The report is rebuilt in RUN_DIR (``bridge-inspect report RUN_DIR``); writes
``docs/results/report.png``, ``report.json`` and ``report.md``. Chromium is the Debian package
(``apt-get install chromium``).
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from executive.io.provenance import RESULTS, provenance, write_result
from executive.io.summary import MissionSummary, Outcome

ROOT = Path(__file__).resolve().parents[1]

CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--hide-scrollbars",
)
PAGE_LIMIT_BYTES = 5_000_000
"""What the page may load (html and every ``src``): the issue's figure for a viaduct_6 mission."""


def synthetic_run(folder: Path, n_columns: int = 6, seed: int = 0) -> Path:
    """A completed run folder of ``n_columns`` 1 x 1 x 3.1 m columns in two rows, each face
    imaged three times (640x480, f = 554 px) straight on from 1 m at 0.3, 0.9 and 1.5 m, with
    a concrete-like texture (coarse blotches and fine grain) that JPEG cannot squeeze to
    nothing: the weight of a viaduct_6 mission's page without running one."""
    import cv2
    import numpy as np

    from executive.io.atomic import write_text_atomic
    from mapping.coverage import box_faces

    rng = np.random.default_rng(seed)
    K = {"fx": 554.2562, "fy": 554.2562, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480}
    cols: list[dict[str, Any]] = []
    recs: list[dict[str, Any]] = []
    for c in range(1, n_columns + 1):
        cx, cy = 3.0 * c, (-2.5 if c % 2 else 2.5)
        cols.append(
            {
                "id": c,
                "center": [cx, cy],
                "size": [1.0, 1.0],
                "yaw": 0.0,
                "height": 3.1,
                "n_points": 400,
                "faces_done": [0, 1, 2, 3],
            }
        )
        (folder / "images" / f"C{c:02d}").mkdir(parents=True, exist_ok=True)
        for fs in box_faces(c, (cx, cy), (1.0, 1.0), 0.0, 3.1):
            n = np.array([*fs.normal_xy, 0.0])
            for k, z in enumerate((0.3, 0.9, 1.5)):
                coarse = rng.integers(80, 200, (12, 16, 3), dtype=np.uint8)
                img = cv2.resize(coarse, (640, 480), interpolation=cv2.INTER_CUBIC)
                img = np.minimum(img.astype(int) + rng.integers(0, 25, img.shape), 255)
                name = f"images/C{c:02d}/f{fs.face}_{k:03d}.png"
                cv2.imwrite(str(folder / name), img.astype(np.uint8))
                z_cam = -n  # looking at the face, level, 1 m out
                x_cam = np.cross(z_cam, [0.0, 0.0, 1.0])  # image right
                y_cam = np.cross(z_cam, x_cam)  # image down
                T = np.eye(4)
                T[:3, :3] = np.stack([x_cam, y_cam, z_cam], axis=1)
                T[:3, 3] = [fs.center_xy[0] + n[0], fs.center_xy[1] + n[1], z]
                recs.append(
                    {
                        "image": name,
                        "column": c,
                        "face": fs.face,
                        "t": float(len(recs)),
                        "pose": [float(T[0, 3]), float(T[1, 3]), 0.0],
                        "T_map_cam": T.ravel().tolist(),
                        "intrinsics": K,
                        "quality": {"sharpness": 500.0},
                    }
                )
    write_text_atomic(folder / "captures.jsonl", "".join(json.dumps(r) + "\n" for r in recs))
    write_text_atomic(folder / "map.json", json.dumps({"columns": cols}))
    done = [(c, f) for c in range(1, n_columns + 1) for f in range(4)]
    summary = MissionSummary(outcome=Outcome.COMPLETED, faces_done=done, images=len(recs))
    summary.write(folder / "summary.json")
    return folder


def chromium_binary() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def screenshot(html: Path, png: Path, window: tuple[int, int], timeout_s: float = 180.0) -> str:
    """Render ``html`` into ``png`` at ``window`` (width, height) px; returns Chromium's
    version line. Raises RuntimeError when Chromium is missing or writes nothing."""
    exe = chromium_binary()
    if exe is None:
        raise RuntimeError("chromium not found: apt-get install -y chromium")
    version = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=60)
    with tempfile.TemporaryDirectory() as profile:
        cmd = [
            exe,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={profile}",
            f"--screenshot={png}",
            f"--window-size={window[0]},{window[1]}",
            html.resolve().as_uri(),
        ]
        png.unlink(missing_ok=True)
        subprocess.run(cmd, capture_output=True, timeout=timeout_s)
    if not png.exists() or png.stat().st_size == 0:
        raise RuntimeError(f"chromium wrote no screenshot of {html}")
    return version.stdout.strip()


def page_weight(html: Path) -> dict[str, Any]:
    """Bytes the page loads (the html and every ``src`` it names) and what it only links."""
    text = html.read_text(encoding="utf-8")
    srcs = [html.parent / s for s in re.findall(r"src='([^']+)'", text)]
    links = set(re.findall(r"href='([^'#][^']*)'", text))
    linked = sum((html.parent / h).stat().st_size for h in links if (html.parent / h).is_file())
    loaded = len(text.encode()) + sum(p.stat().st_size for p in srcs if p.is_file())
    return {
        "html_bytes": len(text.encode()),
        "loaded_bytes": loaded,
        "loaded_files": len(srcs),
        "linked_bytes": linked,
        "linked_files": len(links),
        "absolute_links": bool(re.search(r"(src|href)='(/|file:|\.\.)", text)),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "run_dir",
        type=Path,
        nargs="?",
        help="a mission output folder (default: none, the "
        "screenshot is of the synthetic viaduct_6-sized folder)",
    )
    ap.add_argument("--window", default="1400,2000", help="screenshot size WIDTH,HEIGHT (px)")
    ap.add_argument("--out", type=Path, default=RESULTS, help="results folder (docs/results)")
    args = ap.parse_args(argv)
    from executive.report.inspection import load_run
    from executive.report.page import write_report

    w, h = (int(v) for v in args.window.split(","))
    with tempfile.TemporaryDirectory() as tmp:
        syn = synthetic_run(Path(tmp))
        t0 = time.monotonic()
        syn_html = write_report(syn)
        syn_build_s = time.monotonic() - t0
        syn_weight = page_weight(syn_html)
        run_dir = args.run_dir or syn
        t0 = time.monotonic()
        html = write_report(run_dir) if args.run_dir else syn_html
        build_s = time.monotonic() - t0 if args.run_dir else syn_build_s
        run = load_run(run_dir)
        weight = page_weight(html)
        args.out.mkdir(parents=True, exist_ok=True)
        png = args.out / "report.png"
        version = screenshot(html, png, (w, h))
        n_sheets = len(list((run_dir / "mosaics").glob("*.jpg")))
    s = run.summary
    covs = [f.coverage.covered for f in run.faces if f.coverage is not None]
    sizes = sorted(
        {
            (int(r["intrinsics"]["width"]), int(r["intrinsics"]["height"]))
            for r in run.records
            if r.get("intrinsics")
        }
    )
    gsds = [f.coverage.gsd_min_m * 1e3 for f in run.faces if f.coverage is not None]
    gsds = [g for g in gsds if g == g]
    data = {
        "provenance": provenance(),
        "run": {
            "world": s.world,
            "outcome": s.outcome.value if s.outcome is not None else None,
            "images": len(run.records),
            "faces": len(run.faces),
            "mosaics": n_sheets,
            "faces_at_95": sum(c >= 0.95 for c in covs),
            "covered_mean": round(sum(covs) / len(covs), 4) if covs else None,
            "image_sizes": [list(x) for x in sizes],
            "gsd_finest_mm": round(min(gsds), 3) if gsds else None,
        },
        "page": weight,
        "report_build_s": round(build_s, 2),
        "synthetic_viaduct6": {"page": syn_weight, "report_build_s": round(syn_build_s, 2)},
        "page_limit_bytes": PAGE_LIMIT_BYTES,
        "screenshot": {"file": png.name, "window": [w, h], "chromium": version},
    }
    what = f"a run on `{s.world}`" if args.run_dir else "the synthetic folder below"
    rows = "\n".join(
        ([_row(f"`{s.world}` run", len(run.records), weight, build_s)] if args.run_dir else [])
        + [
            _row(
                "synthetic viaduct_6-sized (6 columns, 72 images of 640x480)",
                72,
                syn_weight,
                syn_build_s,
            )
        ]
    )
    body = f"""
![report screenshot](report.png)

Screenshot of `report.html` ({w}x{h} px, headless {version}) of {what} (outcome
{s.outcome}): {len(run.records)} images, {len(run.faces)} faces, {n_sheets} mosaic
sheets, {sum(c >= 0.95 for c in covs)} faces at >= 95 % coverage; images of
{", ".join(f"{a}x{b}" for a, b in sizes) or "unknown size"}, finest GSD on a face
{min(gsds, default=float("nan")):.2f} mm/px (the target is 2 mm/px).

What the page loads (the html and every `src`; full images and full sheets are only linked),
limit {PAGE_LIMIT_BYTES / 1e6:.0f} MB:

| folder | images | loaded | files | html | linked only | report build |
|---|---|---|---|---|---|---|
{rows}

Absolute links: {"yes" if weight["absolute_links"] or syn_weight["absolute_links"] else "none"}.
"""
    write_result("report", data, "Inspection report: screenshot and page weight", body, args.out)
    ok = max(weight["loaded_bytes"], syn_weight["loaded_bytes"]) < PAGE_LIMIT_BYTES
    ok = ok and not (weight["absolute_links"] or syn_weight["absolute_links"])
    print(f"{png}: page {weight['loaded_bytes'] / 1e6:.2f} MB loaded, rebuilt in {build_s:.1f} s")
    return 0 if ok else 1


def _row(name: str, images: int, weight: dict[str, Any], build_s: float) -> str:
    return (
        f"| {name} | {images} | {weight['loaded_bytes'] / 1e6:.2f} MB | {weight['loaded_files']} "
        f"| {weight['html_bytes'] / 1e3:.0f} kB | {weight['linked_bytes'] / 1e6:.1f} MB "
        f"| {build_s:.1f} s |"
    )


if __name__ == "__main__":
    sys.exit(main())
