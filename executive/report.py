"""``report.html``: what a bridge inspector opens after a mission — a top-down map (column boxes,
face goals, the path; in sim the world's true columns overlaid), per column and face the images
with their quality figures, and the mission timeline. Self-contained HTML + inline SVG; the
images are linked relative to the report, so the folder can be copied as a whole."""

from __future__ import annotations

import html
import json
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

from executive.atomic import write_text_atomic
from executive.captures import read_captures


def _rect(cx: float, cy: float, w: float, d: float, yaw: float) -> list[tuple[float, float]]:
    c, s = math.cos(yaw), math.sin(yaw)
    pts = []
    for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
        x, y = sx * w / 2, sy * d / 2
        pts.append((cx + c * x - s * y, cy + s * x + c * y))
    return pts


def _world_to_map(
    map_to_world: list[float] | None, x: float, y: float, yaw: float = 0.0
) -> tuple[float, float, float]:
    if not map_to_world:
        return x, y, yaw
    mx, my, myaw = map_to_world
    dx, dy = x - mx, y - my
    c, s = math.cos(-myaw), math.sin(-myaw)
    return c * dx - s * dy, s * dx + c * dy, yaw - myaw


def map_svg(summary: dict[str, Any], captures: list[dict[str, Any]], size_px: int = 640) -> str:
    """Top-down map in the map frame (x right, y up), metres scaled to ``size_px``."""
    shapes: list[tuple[str, list[tuple[float, float]], str]] = []
    m2w = summary.get("map_to_world")
    for tc in summary.get("true_columns", []):
        x, y, yaw = _world_to_map(m2w, tc["x"], tc["y"], tc.get("yaw_rad", 0.0))
        shapes.append(
            (
                "polygon",
                _rect(x, y, tc["width"], tc["depth"], yaw),
                "fill:none;stroke:#2a9d8f;stroke-dasharray:4 3;stroke-width:2",
            )
        )
    for col in summary.get("columns", []):
        cx, cy = col["center_xy"]
        shapes.append(
            (
                "polygon",
                _rect(cx, cy, col["size"][0], col["size"][1], col["yaw_rad"]),
                "fill:#e6394633;stroke:#e63946;stroke-width:2",
            )
        )
    path = [(p[1], p[2]) for p in summary.get("path", [])]
    pts = [p for _, ps, _ in shapes for p in ps] + path
    goals = [
        (g[1], g[2], g[3], g[4]) for col in summary.get("columns", []) for g in col.get("goals", [])
    ]
    pts += [(g[0], g[1]) for g in goals]
    shots = [(c["pose"][0], c["pose"][1]) for c in captures if c.get("pose")]
    pts += shots
    if not pts:
        return "<p>(nothing mapped)</p>"
    xs, ys = [p[0] for p in pts], [p[1] for p in pts]
    x0, x1, y0, y1 = min(xs) - 1, max(xs) + 1, min(ys) - 1, max(ys) + 1
    scale = size_px / max(x1 - x0, y1 - y0)
    W, H = (x1 - x0) * scale, (y1 - y0) * scale

    def P(x: float, y: float) -> str:
        return f"{(x - x0) * scale:.1f},{(y1 - y) * scale:.1f}"

    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{W:.0f}" height="{H:.0f}" style="background:#fafafa;border:1px solid #ccc">'
    ]
    for kind, ps, style in shapes:
        out.append(f'<{kind} points="{" ".join(P(*p) for p in ps)}" style="{style}"/>')
    for col in summary.get("columns", []):
        out.append(
            f'<text x="{P(*col["center_xy"]).split(",")[0]}" y="{P(*col["center_xy"]).split(",")[1]}" font-size="12" text-anchor="middle">C{col["id"]:02d}</text>'
        )
    if path:
        out.append(
            f'<polyline points="{" ".join(P(*p) for p in path)}" style="fill:none;stroke:#457b9d;stroke-width:1.5"/>'
        )
    for gx, gy, gyaw, valid in goals:
        colr = "#f4a261" if valid else "#999"
        ex, ey = gx + 0.3 * math.cos(gyaw), gy + 0.3 * math.sin(gyaw)
        out.append(
            f'<circle cx="{P(gx, gy).split(",")[0]}" cy="{P(gx, gy).split(",")[1]}" r="4" fill="{colr}"/>'
        )
        out.append(
            f'<line x1="{P(gx, gy).split(",")[0]}" y1="{P(gx, gy).split(",")[1]}" x2="{P(ex, ey).split(",")[0]}" y2="{P(ex, ey).split(",")[1]}" stroke="{colr}" stroke-width="2"/>'
        )
    for sx, sy in shots:
        out.append(
            f'<circle cx="{P(sx, sy).split(",")[0]}" cy="{P(sx, sy).split(",")[1]}" r="2.5" fill="#1d3557"/>'
        )
    out.append("</svg>")
    legend = (
        '<p class="legend"><span style="color:#e63946">■ mapped column boxes</span> · '
        '<span style="color:#2a9d8f">┅ true columns (sim)</span> · <span style="color:#f4a261">● face goals</span> · '
        '<span style="color:#457b9d">— path</span> · <span style="color:#1d3557">● image poses</span></p>'
    )
    return "".join(out) + legend


def _fmt(v: Any, nd: int = 2) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.{nd}f}"
    return html.escape(str(v))


def write_report(out_dir: str | Path) -> Path:
    """Write ``out_dir/report.html`` from the folder's summary.json and captures.jsonl."""
    d = Path(out_dir)
    summary_path = d / "summary.json"
    if not summary_path.exists():
        raise FileNotFoundError(f"{summary_path}: no summary.json to report on")
    summary = json.loads(summary_path.read_text(encoding="utf-8"))
    captures = read_captures(d / "captures.jsonl")
    by_face: dict[int, dict[int, list[dict[str, Any]]]] = defaultdict(lambda: defaultdict(list))
    for c in captures:
        by_face[int(c["column"])][int(c["face"])].append(c)
    keys = [
        ("outcome", "outcome"),
        ("world", "world"),
        ("tree", "tree"),
        ("seed", "seed"),
        ("standoff_m", "stand-off (m)"),
        ("sim_time_s", "sim time (s)"),
        ("wall_time_s", "wall time (s)"),
        ("columns_mapped", "columns mapped"),
        ("faces_captured", "faces captured"),
        ("images", "images"),
        ("collisions", "collisions"),
        ("nav_failures", "navigation failures"),
        ("message", "message"),
    ]
    rows = "".join(
        f"<tr><th>{label}</th><td>{_fmt(summary.get(k))}</td></tr>"
        for k, label in keys
        if k in summary
    )
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>Bridge inspection report</title>",
        "<style>body{font-family:sans-serif;margin:2em;color:#222}table{border-collapse:collapse}"
        "th,td{border:1px solid #ddd;padding:3px 8px;text-align:left;font-size:13px}"
        ".img{display:inline-block;margin:4px;vertical-align:top;font-size:12px}"
        ".img img{width:200px;display:block;border:1px solid #999}.legend{font-size:13px}</style></head><body>",
        "<h1>Bridge inspection report</h1>",
        f"<table>{rows}</table>",
        "<h2>Map (map frame)</h2>",
        map_svg(summary, captures),
        "<h2>Images per column and face</h2>",
    ]
    if not by_face:
        parts.append("<p>No images were taken.</p>")
    for col in sorted(by_face):
        parts.append(f"<h3>Column C{col:02d}</h3>")
        for face in sorted(by_face[col]):
            parts.append(f"<h4>Face {face} ({len(by_face[col][face])} images)</h4><div>")
            for c in by_face[col][face]:
                q = c.get("quality") or {}
                pw = c.get("pose_world")
                parts.append(
                    f"<div class='img'><a href='{html.escape(c['image'])}'><img src='{html.escape(c['image'])}'></a>"
                    f"t = {_fmt(c.get('t'), 1)} s<br>sharpness {_fmt(q.get('sharpness'), 0)}<br>"
                    f"distance {_fmt(q.get('distance_m'))} m<br>view angle {_fmt(q.get('view_angle_deg'), 1)}°<br>"
                    f"column share {_fmt(q.get('column_share'))}<br>retakes {_fmt(c.get('retakes'))}"
                    + (f"<br>true pose ({pw[0]:.2f}, {pw[1]:.2f})" if pw else "")
                    + "</div>"
                )
            parts.append("</div>")
    parts.append("<h2>Timeline</h2><table><tr><th>t (s)</th><th>event</th><th></th></tr>")
    for e in summary.get("timeline", []):
        parts.append(
            f"<tr><td>{e['t']:.1f}</td><td>{html.escape(e['kind'])}</td><td>{html.escape(e['text'])}</td></tr>"
        )
    parts.append("</table></body></html>")
    path = d / "report.html"
    write_text_atomic(path, "\n".join(parts))
    return path
