"""The report figure: rebuild a run folder's report, open it in headless Chromium, take a
screenshot (the coverage table, the map and the mosaic sheets), and weigh what the page loads.

    python -m benchmarks.report_screenshot RUN_DIR [--window 1400,2000]

The report is rebuilt in RUN_DIR (``bridge-inspect report RUN_DIR``); writes
``docs/results/report.png``, ``report.json`` and ``report.md``. Chromium is the Debian package
(``apt-get install chromium``).
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from executive.provenance import RESULTS, provenance, write_result  # noqa: E402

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
    ap.add_argument("run_dir", type=Path, help="a mission output folder")
    ap.add_argument("--window", default="1400,2000", help="screenshot size WIDTH,HEIGHT (px)")
    ap.add_argument("--out", type=Path, default=RESULTS, help="results folder (docs/results)")
    args = ap.parse_args(argv)
    from executive.inspection import load_run
    from executive.report import write_report

    w, h = (int(v) for v in args.window.split(","))
    t0 = time.monotonic()
    html = write_report(args.run_dir)
    build_s = time.monotonic() - t0
    run = load_run(args.run_dir)
    weight = page_weight(html)
    args.out.mkdir(parents=True, exist_ok=True)
    png = args.out / "report.png"
    version = screenshot(html, png, (w, h))
    s = run.summary
    covs = [f.coverage.covered for f in run.faces if f.coverage is not None]
    data = {
        "provenance": provenance(),
        "run": {
            "world": s.get("world"),
            "outcome": s.get("outcome"),
            "images": len(run.records),
            "faces": len(run.faces),
            "mosaics": len(list((args.run_dir / "mosaics").glob("*.jpg"))),
            "faces_at_95": sum(c >= 0.95 for c in covs),
            "covered_mean": round(sum(covs) / len(covs), 4) if covs else None,
        },
        "page": weight,
        "page_limit_bytes": PAGE_LIMIT_BYTES,
        "report_build_s": round(build_s, 2),
        "screenshot": {"file": png.name, "window": [w, h], "chromium": version},
    }
    mb = weight["loaded_bytes"] / 1e6
    body = f"""
![report screenshot](report.png)

Screenshot of `report.html` ({w}x{h} px, headless {version}) of a run on `{s.get("world")}`
(outcome {s.get("outcome")}): {len(run.records)} images, {len(run.faces)} faces, {data["run"]["mosaics"]}
mosaic sheets; {data["run"]["faces_at_95"]} faces at >= 95 % coverage.

| | |
|---|---|
| page as loaded (html + every `src`) | {mb:.2f} MB ({weight["loaded_files"]} files; limit {PAGE_LIMIT_BYTES / 1e6:.0f} MB) |
| html | {weight["html_bytes"] / 1e3:.0f} kB |
| linked only (full images, full sheets) | {weight["linked_bytes"] / 1e6:.1f} MB in {weight["linked_files"]} files |
| absolute links | {"yes" if weight["absolute_links"] else "none"} |
| report rebuild (mosaics, thumbnails, page) | {build_s:.1f} s |
"""
    write_result("report", data, "Inspection report: screenshot and page weight", body, args.out)
    print(f"{png}: page {mb:.2f} MB loaded, rebuilt in {build_s:.1f} s")
    return 0 if weight["loaded_bytes"] < PAGE_LIMIT_BYTES and not weight["absolute_links"] else 1


if __name__ == "__main__":
    sys.exit(main())
