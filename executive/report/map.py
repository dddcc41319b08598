"""The report's map: a top-down SVG of a run in the map frame (x right, y up) with a grid, a
scale bar, a north arrow, the mapped boxes with their column ids and a bearing letter on every
face, the true columns in sim (red where never mapped), the path and the image poses. Inline
in the page, so it needs no file of its own."""

from __future__ import annotations

import html
import math

from executive.report.inspection import InspectionRun


def _e(v: object) -> str:
    return html.escape(str(v), quote=True)


def _nice_step(span_m: float) -> float:
    for step in (0.5, 1.0, 2.0, 5.0, 10.0, 20.0):
        if span_m / step <= 12:
            return step
    return 50.0


def map_svg(run: InspectionRun, size_px: int = 720, good_share: float = 0.95) -> str:
    """Top-down map in the map frame (x right, y up): grid, scale bar, north arrow, mapped boxes
    with their ids and face labels (green where ``good_share`` of the face is covered), true
    columns (sim), the path and the image poses."""
    s = run.summary
    pts: list[tuple[float, float]] = []
    boxes = []
    for col in run.columns:
        ps = _rect(*col.center_xy, *col.size, col.yaw_rad)
        boxes.append((col, ps))
        pts += ps
    trues = [(t, _rect(*t.center_xy, *t.size, t.yaw_rad)) for t in run.true_columns]
    pts += [p for _, ps in trues for p in ps]
    path = [(float(p[1]), float(p[2])) for p in s.path or [] if len(p) >= 3]
    shots = [(float(r["pose"][0]), float(r["pose"][1])) for r in run.records if r.get("pose")]
    pts += path + shots
    if not pts:
        return "<p>(nothing mapped)</p>"
    xs, ys = [p[0] for p in pts], [p[1] for p in pts]
    x0, x1, y0, y1 = min(xs) - 1.5, max(xs) + 1.5, min(ys) - 1.5, max(ys) + 1.5
    k = size_px / max(x1 - x0, y1 - y0)
    W, H = (x1 - x0) * k, (y1 - y0) * k + 30

    def X(x: float) -> float:
        return (x - x0) * k

    def Y(y: float) -> float:
        return (y1 - y) * k

    def P(ps: list[tuple[float, float]]) -> str:
        return " ".join(f"{X(x):.1f},{Y(y):.1f}" for x, y in ps)

    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{W:.0f}" height="{H:.0f}" font-size="11" style="background:#fcfcfc;border:1px solid #ccc">'
    ]
    step = _nice_step(max(x1 - x0, y1 - y0))
    g = math.ceil(x0 / step) * step
    while g <= x1:
        out.append(
            f'<line x1="{X(g):.1f}" y1="0" x2="{X(g):.1f}" y2="{Y(y0):.1f}" stroke="#e4e4e4"/>'
        )
        out.append(f'<text x="{X(g) + 2:.1f}" y="{Y(y0) - 3:.1f}" fill="#999">{g:g}</text>')
        g += step
    g = math.ceil(y0 / step) * step
    while g <= y1:
        out.append(f'<line x1="0" y1="{Y(g):.1f}" x2="{W:.1f}" y2="{Y(g):.1f}" stroke="#e4e4e4"/>')
        out.append(f'<text x="2" y="{Y(g) - 2:.1f}" fill="#999">{g:g}</text>')
        g += step
    for t, ps in trues:
        mapped = t.id in run.matches.values()
        colr = "#2a9d8f" if mapped else "#d62828"
        out.append(
            f'<polygon points="{P(ps)}" style="fill:none;stroke:{colr};stroke-dasharray:4 3;stroke-width:2"/>'
        )
        if not mapped:
            out.append(
                f'<text x="{X(t.center_xy[0]):.1f}" y="{Y(t.center_xy[1]) + 4:.1f}" text-anchor="middle" fill="{colr}">{_e(t.id)} not mapped</text>'
            )
    if path:
        out.append(
            f'<polyline points="{P(path)}" style="fill:none;stroke:#457b9d;stroke-width:1.5"/>'
        )
    for x, y in shots:
        out.append(f'<circle cx="{X(x):.1f}" cy="{Y(y):.1f}" r="2.5" fill="#1d3557"/>')
    faces = {(f.column_id, f.face): f for f in run.faces}
    for col, ps in boxes:
        out.append(
            f'<polygon points="{P(ps)}" style="fill:#e6394633;stroke:#e63946;stroke-width:2"/>'
        )
        name = faces[(col.id, 0)].column_name if (col.id, 0) in faces else f"C{col.id:02d}"
        out.append(
            f'<text x="{X(col.center_xy[0]):.1f}" y="{Y(col.center_xy[1]) + 4:.1f}" text-anchor="middle" font-weight="bold">{_e(name)}</text>'
        )
        for fi in range(4):
            f = faces.get((col.id, fi))
            if f is None:
                continue
            cx, cy = f.surface.center_xy
            nx, ny = f.surface.normal_xy
            colr = "#2b8a3e" if f.coverage and f.coverage.covered >= good_share else "#b45309"
            out.append(
                f'<text x="{X(cx + 0.3 * nx):.1f}" y="{Y(cy + 0.3 * ny) + 4:.1f}" text-anchor="middle" fill="{colr}">{_e(f.compass)}</text>'
            )
    # scale bar and north arrow (north is at heading_deg counter-clockwise from map +x)
    bar = step if step * k <= W / 3 else step / 2
    yb = H - 12
    out.append(
        f'<line x1="10" y1="{yb:.1f}" x2="{10 + bar * k:.1f}" y2="{yb:.1f}" stroke="#000" stroke-width="3"/>'
    )
    out.append(f'<text x="{14 + bar * k:.1f}" y="{yb + 4:.1f}">{bar:g} m</text>')
    a = math.radians(run.heading_deg)
    ax, ay = W - 40, 44.0
    tx, ty = ax + 26 * math.cos(a), ay - 26 * math.sin(a)
    out.append(
        f'<line x1="{ax:.1f}" y1="{ay:.1f}" x2="{tx:.1f}" y2="{ty:.1f}" stroke="#000" stroke-width="2.5"/>'
    )
    out.append(f'<circle cx="{tx:.1f}" cy="{ty:.1f}" r="3.5"/>')
    out.append(
        f'<text x="{tx + 11 * math.cos(a):.1f}" y="{ty - 11 * math.sin(a) + 5:.1f}" text-anchor="middle" font-weight="bold" font-size="14">N</text>'
    )
    out.append("</svg>")
    legend = (
        "<p class='note'><span style='color:#e63946'>■ mapped column boxes</span> · "
        "<span style='color:#2a9d8f'>┅ true columns (sim)</span> · "
        "<span style='color:#d62828'>┅ never mapped</span> · face letters: bearing of the "
        "outward normal (green: covered) · <span style='color:#457b9d'>— path</span> · "
        f"<span style='color:#1d3557'>● image poses</span> · grid {step:g} m, map frame</p>"
    )
    return "".join(out) + legend


def _rect(cx: float, cy: float, w: float, d: float, yaw: float) -> list[tuple[float, float]]:
    c, s = math.cos(yaw), math.sin(yaw)
    return [
        (cx + c * sx * w / 2 - s * sy * d / 2, cy + s * sx * w / 2 + c * sy * d / 2)
        for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))
    ]
