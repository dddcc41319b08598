"""``report.html``: what a bridge inspector opens after a mission.

Per column and face (named by the bridge's column id where known and by the compass bearing of
the face's outward normal): the coverage at the target ground sampling distance, the GSD range,
the face's mosaic sheet and its images as small thumbnails linking the full images; what was
missed, skipped or never mapped and why; a map with grid, scale bar, column ids and face labels;
where the robot's time went; the mission's events and collisions (SLAM corrections left out:
they stay in summary.json and ticks.jsonl). One folder (``report.html``, ``thumbs/``, ``mosaics/``,
``images/``) with relative links only, so it can be copied and opened anywhere. Written
atomically; the inputs are never modified.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from executive.io.atomic import write_text_atomic
from executive.io.summary import MissionSummary
from executive.report.inspection import FaceReport, InspectionRun, load_run
from executive.report.map import map_svg
from executive.report.mosaic import Mosaic, MosaicParams, write_mosaics, write_thumbnail
from mapping.viewplan import unreachable_text

THUMB_WIDTH_PX = 240
SHEET_PREVIEW_WIDTH_PX = 180
MAP_SIZE_PX = 520
GLANCE_WIDTH_PX = 58
GOOD_SHARE = 0.95
"""Coverage at or above this share counts as complete (the issue's figure)."""
HIDDEN_EVENT_KINDS = frozenset({"slam"})
"""Timeline kinds left out of the page: SLAM map corrections are internals, not mission events."""

_CSS = (
    "body{font-family:sans-serif;margin:1.5em;color:#222;max-width:1360px}"
    "table{border-collapse:collapse;margin:.4em 0}"
    "th,td{border:1px solid #ddd;padding:2px 6px;text-align:left;font-size:12px}"
    ".cov td{white-space:nowrap}th{background:#f3f3f3}td.n{text-align:right}.ok{background:#e3f4e3}.part{background:#fdf0d8}"
    ".none{background:#f8dede}.face{display:inline-block;vertical-align:top;margin:6px 14px 14px 0}"
    ".face h4{margin:.2em 0}.sheet{float:left;margin-right:8px}.sheet img{border:1px solid #999}"
    ".thumbs{display:inline-block;max-width:520px}.img{display:inline-block;margin:2px;"
    "font-size:11px;vertical-align:top}.img img{width:120px;display:block;border:1px solid #999}"
    ".top{display:flex;gap:28px;align-items:flex-start;flex-wrap:wrap}"
    ".top>div:first-child{flex:1 1 600px;min-width:0}.top>div:last-child{flex:0 0 540px}"
    ".glance{max-width:560px}.gl{display:inline-block;width:64px;margin:0 3px 6px 0;"
    "font-size:11px;text-align:center;color:#222;text-decoration:none;vertical-align:top}"
    ".gl img{border:1px solid #999}"
    ".note{font-size:13px;color:#555}h2{border-bottom:1px solid #ccc;margin-top:1.4em}"
)


def _e(v: Any) -> str:
    return html.escape(str(v), quote=True)


def _num(v: Any, nd: int = 2) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if isinstance(v, float):
        return f"{v:.{nd}f}"
    return _e(v)


def _pct(v: float | None) -> str:
    return "–" if v is None or not math.isfinite(v) else f"{100 * v:.0f} %"


def _cls(v: float | None) -> str:
    if v is None or not math.isfinite(v) or v <= 0:
        return "none"
    return "ok" if v >= GOOD_SHARE else "part"


def _table(
    head: list[str], rows: list[list[str]], cls: list[str] | None = None, klass: str = ""
) -> str:
    h = "".join(f"<th>{x}</th>" for x in head)
    body = "".join(
        f"<tr class='{cls[i] if cls else ''}'>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>"
        for i, r in enumerate(rows)
    )
    return f"<table class='{klass}'><tr>{h}</tr>{body}</table>"


def summary_table(run: InspectionRun) -> str:
    s = run.summary
    keys = [
        ("outcome", "outcome"),
        ("message", "message"),
        ("world", "world"),
        ("tree", "tree"),
        ("seed", "seed"),
        ("standoff_m", "stand-off (m)"),
        ("sim_time_s", "mission time (s)"),
        ("wall_time_s", "wall time (s)"),
        ("columns_mapped", "columns mapped"),
        ("faces_captured", "faces captured"),
        ("images", "images"),
        ("collisions", "collisions"),
        ("nav_failures", "navigation failures"),
    ]
    given = s.to_json()  # the keys the summary holds (DESIGN.md's even when null)
    rows = [[label, _num(given[k])] for k, label in keys if k in given]
    if s.tree is not None:
        rows[[r[0] for r in rows].index("tree")][1] = _e(Path(s.tree).stem)
    if run.true_columns:
        rows.append(["columns in the world (sim)", str(len(run.true_columns))])
    covs = [f.coverage.covered for f in run.faces if f.coverage is not None]
    if covs:
        done = sum(c >= GOOD_SHARE for c in covs)
        rows.append(
            [
                f"faces ≥ {GOOD_SHARE:.0%} covered",
                f"{done} of {len(covs)} (mean {_pct(sum(covs) / len(covs))})",
            ]
        )
    per_row = 4
    cells = [f"<th>{a}</th><td>{b}</td>" for a, b in rows]
    body = "".join(
        "<tr>" + "".join(cells[i : i + per_row]) + "</tr>" for i in range(0, len(cells), per_row)
    )
    return f"<table>{body}</table>"


def coverage_table(run: InspectionRun, mosaics: Mapping[str, Mosaic]) -> str:
    p = run.params
    axis = any(f.axis_label for f in run.faces)
    sim = any(f.true_coverage is not None for f in run.faces)
    head = ["column", "face"] + (["bridge axis"] if axis else [])
    head += [
        "status",
        "img",
        f"≤ {p.target_gsd_m * 1e3:g} mm/px",
        f"bottom {p.fine_height_m:g} m ≤ {p.fine_gsd_m * 1e3:g} mm/px",
    ]
    head += ["true face (sim)"] if sim else []
    head += ["GSD finest / median mm/px", "imaged to / height m", "height", ""]
    rows, cls = [], []
    for f in run.faces:
        c = f.coverage
        row = [_e(f.column_name), f"<a href='#{f.key}'>{_e(f.compass)}</a>"]
        row += [_e(f.axis_label or "")] if axis else []
        row += [
            _e(f.status),
            str(len(f.images)),
            _pct(c.covered if c else None),
            _pct(c.fine_covered if c else None),
        ]
        if sim:
            row.append(_pct(f.true_coverage.covered) if f.true_coverage else "–")
        row += [
            f"{_num(c.gsd_min_m * 1e3)} / {_num(c.gsd_median_m * 1e3)}" if c else "–",
            f"{_num(c.covered_top_m)} / {_num(f.surface.height_m)}" if c else "–",
            _e(f.height_basis),
            f"<a href='{_e(mosaics[f.key].path.as_posix())}'>sheet</a>" if f.key in mosaics else "",
        ]
        rows.append(row)
        cls.append(_cls(c.covered if c else None))
    return _table(head, rows, cls, klass="cov")


def missed_tables(run: InspectionRun) -> str:
    """What was missed or skipped and why (faces only partly imaged, for no reported reason,
    one row per column); columns never mapped (sim); mapped boxes matching no true column."""
    s = run.summary
    t = run.params.target_gsd_m * 1e3
    rows = []
    partial: dict[str, list[FaceReport]] = {}
    for f in run.faces:
        c = f.coverage
        why = "; ".join(f.reasons)
        if f.status == "skipped":
            rows.append([f.column_name, f.label, "skipped", why or "given up by the mission"])
        elif f.status == "open" and not f.images:
            end = f"mission ended ({s.outcome or '?'}) before this face"
            rows.append([f.column_name, f.label, "not imaged", "; ".join(filter(None, [end, why]))])
        elif f.status == "open":
            end = f"mission ended ({s.outcome or '?'}) during this face"
            rows.append([f.column_name, f.label, "unfinished", "; ".join(filter(None, [end, why]))])
        elif c is not None and c.covered < GOOD_SHARE:
            if why:
                what = f"{_pct(c.covered)} at ≤ {t:g} mm/px"
                rows.append([f.column_name, f.label, "partly imaged", f"{what}; {why}"])
            else:
                partial.setdefault(f.column_name, []).append(f)
    for name, fs in partial.items():
        tops = [f.coverage.covered_top_m for f in fs if f.coverage is not None]
        heights = [f.surface.height_m for f in fs]
        faces = ", ".join(
            f"{f.compass} {_pct(f.coverage.covered if f.coverage else None)}" for f in fs
        )
        finest = [f.coverage.gsd_min_m * 1e3 for f in fs if f.coverage is not None]
        finest = [g for g in finest if math.isfinite(g)]
        if max(tops, default=0.0) > 0:
            what = (
                f"imaged at ≤ {t:g} mm/px up to {min(tops):.2f}–{max(tops):.2f} m of "
                f"{max(heights):.2f} m"
            )
        elif finest:
            what = f"nowhere at ≤ {t:g} mm/px: the finest is {min(finest):.1f} mm/px"
        else:
            what = "no image shows these faces"
        what += "; the mission reported no failure there"
        rows.append([name, faces, "partly imaged", what])
    parts = ["<h2 id='missed'>Missed, skipped and open faces</h2>"]
    parts.append(
        _table(["column", "face", "what", "why"], [[_e(x) for x in r] for r in rows])
        if rows
        else "<p>Every mapped face was imaged at the target coverage.</p>"
    )
    nav = s.nav_failures
    if nav:
        parts.append(f"<p class='note'>{int(nav)} navigation failures in all (reasons above).</p>")
    if run.true_columns:
        miss = run.unmapped
        parts.append("<h3>Columns never mapped (against the simulated world)</h3>")
        parts.append(
            _table(
                ["column", "world x, y (m)", "size (m)"],
                [
                    [
                        _e(t.id),
                        f"{t.world_xy[0]:.2f}, {t.world_xy[1]:.2f}",
                        f"{t.size[0]:g} × {t.size[1]:g}",
                    ]
                    for t in miss
                ],
            )
            if miss
            else "<p>Every column of the world was mapped.</p>"
        )
        if run.unmatched_mapped:
            ids = ", ".join(f"C{i:02d}" for i in run.unmatched_mapped)
            parts.append(f"<p>Mapped boxes near no true column (false positives?): {ids}.</p>")
    return "\n".join(parts)


def view_plan_table(run: InspectionRun) -> str:
    """What each face's view plan promised (``summary.json`` ``view_plans``, written by the
    ``inspect_coverage`` tree's PlanFaceViews): views and poses planned, taken and missed, the
    coverage the plan predicted, the face height it planned for and where that came from, and
    what it could not reach and why. Empty when the mission planned no views."""
    plans = run.summary.view_plans or []
    if not plans:
        return ""
    names = {(f.column_id, f.face): (f.column_name, f.label) for f in run.faces}
    rows, cls = [], []
    for p in plans:
        cid, face = int(p.get("column", -1)), int(p.get("face", -1))
        col, label = names.get((cid, face), (f"C{cid:02d}", f"face {face}"))
        unreach = float(p.get("unreachable") or 0.0)
        blocked = float(p.get("blocked") or 0.0)
        limits = []
        if unreach > 0:  # the timeline's wording (behaviors.viewing)
            above = p.get("unreachable_above_m")
            limits.append(
                unreachable_text(
                    unreach,
                    str(p.get("reason") or ""),
                    p.get("reached_m"),
                    None if above is None else float(above),
                )
            )
        if blocked > 0:
            limits.append(f"{_pct(blocked)} blocked")
        if p.get("reason"):
            limits.append(str(p["reason"]))
        taken, missed = int(p.get("taken") or 0), int(p.get("missed") or 0)
        rows.append(
            [
                _e(col),
                _e(label),
                f"{int(p.get('views') or 0)} / {int(p.get('poses') or 0)}",
                f"{taken} / {missed}",
                _pct(p.get("predicted_coverage")),
                f"{_num(p.get('face_height_m'))} m ({_e(p.get('height_source') or '?')})",
                "yes" if p.get("tilt_head") else "no",
                _e("; ".join(limits)) or "–",
            ]
        )
        cls.append("none" if missed and not taken else "part" if missed or unreach else "ok")
    head = ["column", "face", "views / poses", "taken / missed", "predicted", "height planned"]
    head += ["tilt head", "not reachable"]
    return (
        "<h2 id='plans'>View plans</h2>"
        + _table(head, rows, cls)
        + "<p class='note'>Predicted: the face area the planned views image at the target GSD "
        "(coverage model, mapped face). Height planned: the face's top the plan used, from the "
        "underside of the structure seen above the column, the column's own points (a lower "
        "bound) or the tree's port.</p>"
    )


def face_section(run: InspectionRun, f: FaceReport, mosaic: Mosaic | None) -> str:
    """One face: its sheet preview and its images as thumbnails, each linking the full file."""
    c = f.coverage
    head = (
        f"<h4 id='{f.key}'>{_e(f.column_name)} · {_e(f.label)} face "
        f"<span class='note'>(mission C{f.column_id:02d} f{f.face}, bearing {round(f.bearing_deg) % 360}°, "
        f"{_e(f.status)})</span></h4>"
    )
    stats = (
        f"<p class='note'>covered {_pct(c.covered)} at ≤ {run.params.target_gsd_m * 1e3:g} mm/px, "
        f"bottom metre {_pct(c.fine_covered)} at ≤ {run.params.fine_gsd_m * 1e3:g} mm/px, GSD "
        f"{_num(c.gsd_min_m * 1e3)}–{_num(c.gsd_median_m * 1e3)} mm/px (finest–median)"
        + (f", true face {_pct(f.true_coverage.covered)}" if f.true_coverage else "")
        + "</p>"
        if c
        else ""
    )
    parts = [f"<div class='face'>{head}{stats}"]
    if mosaic is not None:
        thumb = Path("thumbs") / f"sheet_{f.key}.jpg"
        if write_thumbnail(run.folder / mosaic.path, run.folder / thumb, SHEET_PREVIEW_WIDTH_PX):
            parts.append(
                f"<div class='sheet'><a href='{_e(mosaic.path.as_posix())}'><img src='{_e(thumb.as_posix())}' "
                f"width='{SHEET_PREVIEW_WIDTH_PX}' alt='mosaic of {_e(f.key)}'></a><br>"
                f"<span class='note'>sheet {mosaic.res_m * 1e3:.1f} mm/px, {mosaic.n_images} images</span></div>"
            )
    elif f.images:
        parts.append("<p class='note'>No sheet: no image could be placed on this face.</p>")
    parts.append("<div class='thumbs'>")
    if not f.images:
        parts.append("<p>Not imaged.</p>")
    parts += [image_tile(run, im.record, im.gsd_mm, im.view_angle_deg) for im in f.images]
    parts.append("</div></div>")
    return "".join(parts)


def image_tile(
    run: InspectionRun, rec: Mapping[str, Any], gsd_mm: float | None, angle_deg: float | None
) -> str:
    """One image: its thumbnail (made here) linking the full file, with its figures."""
    rel = Path(str(rec["image"]))
    parts = rel.with_suffix("").parts
    thumb = Path("thumbs") / ("_".join(parts[1:] if parts[0] == "images" else parts) + ".jpg")
    ok = write_thumbnail(run.folder / rel, run.folder / thumb, THUMB_WIDTH_PX)
    q = rec.get("quality") or {}
    src = f"<img src='{_e(thumb.as_posix())}' alt='{_e(rel.name)}'>" if ok else "(missing)"
    return (
        f"<div class='img'><a href='{_e(rel.as_posix())}'>{src}</a>"
        f"t {_num(rec.get('t'), 1)} s · GSD {_num(gsd_mm)} mm/px<br>"
        f"view {_num(angle_deg, 0)}° · sharpness {_num(q.get('sharpness'), 0)}</div>"
    )


def orphan_images(run: InspectionRun) -> str:
    """Images of columns the final map no longer holds (merged or dropped boxes): still the
    mission's data, so still on the page."""
    ids = {c.id for c in run.columns}
    recs = [r for r in run.records if int(r.get("column", -1)) not in ids]
    if not recs:
        return ""
    cols = sorted({int(r.get("column", -1)) for r in recs})
    names = ", ".join(f"C{c:02d}" for c in cols)
    tiles = "".join(image_tile(run, r, None, None) for r in recs)
    return (
        f"<h3>Images of columns no longer in the map ({names})</h3><p class='note'>The map "
        f"merged or dropped these boxes after the images were taken.</p><div>{tiles}</div>"
    )


def time_table(summary: MissionSummary) -> str:
    tb = summary.time_budget or {}
    acts = tb.get("by_activity_s") or {}
    total = float(tb.get("total_s") or sum(acts.values()) or 0.0)
    if not acts:
        return "<p>No time budget in summary.json.</p>"
    rows = [
        [_e(a), f"{float(v):.1f}", _pct(float(v) / total if total else None)]
        for a, v in acts.items()
    ]
    rows.append(["total", f"{total:.1f}", ""])
    return _table(["activity", "robot time (s)", "share"], rows)


def collision_text(c: Mapping[str, Any]) -> str:
    """One collision event of ``summary.json`` (``collision_events``) as the events table says
    it: what was hit, by which leaf, at which command and tracking state, where."""
    v, w = c.get("cmd") or (0.0, 0.0)
    x, y = (c.get("pose_world") or (math.nan, math.nan))[:2]
    cost = c.get("grid_cost")
    return (
        f"hit {c.get('body', '?')} while {c.get('leaf') or '?'} ran "
        f"(v {float(v):.2f} m/s, w {float(w):.2f} rad/s, tracking {c.get('tracking', '?')}) "
        f"at ({float(x):.2f}, {float(y):.2f}); the grid's cost there: "
        + ("none" if cost is None else str(cost))
    )


def events_table(summary: MissionSummary) -> str:
    """The mission's timeline with the collisions (``collision_events``) in it, by time."""
    events = summary.timeline or []
    shown = [e for e in events if e.get("kind") not in HIDDEN_EVENT_KINDS]
    hidden = len(events) - len(shown)
    shown += [
        {"t": c.get("t", 0), "kind": "collision", "text": collision_text(c)}
        for c in summary.collision_events or []
    ]
    shown.sort(key=lambda e: float(e.get("t", 0)))
    rows = [
        [f"{float(e.get('t', 0)):.1f}", _e(e.get("kind", "")), _e(e.get("text", ""))] for e in shown
    ]
    note = ""
    if hidden:
        note = (
            f"<p class='note'>{hidden} SLAM map corrections left out "
            "(summary.json timeline, ticks.jsonl).</p>"
        )
    return _table(["t (s)", "event", ""], rows) + note


_GLANCE = "<!-- sheets at a glance -->"


def sheets_at_a_glance(run: InspectionRun) -> str:
    """Every face's sheet preview, small, each linking its face's section: where coverage is
    missing shows at once (hatched)."""
    items = []
    for f in run.faces:
        thumb = Path("thumbs") / f"sheet_{f.key}.jpg"
        if not (run.folder / thumb).exists():
            continue
        cov = _pct(f.coverage.covered) if f.coverage else "–"
        items.append(
            f"<a class='gl' href='#{f.key}'><img src='{_e(thumb.as_posix())}' "
            f"width='{GLANCE_WIDTH_PX}' alt='{_e(f.key)}'><br>{_e(f.column_name)} "
            f"{_e(f.compass)}<br>{cov}</a>"
        )
    if not items:
        return ""
    return "<h2 id='sheets'>Sheets at a glance</h2><div class='glance'>" + "".join(items) + "</div>"


def write_report(
    out_dir: str | Path,
    heading_deg: float | None = None,
    column_names: Mapping[int, str] | None = None,
    soffit_m: float | None = None,
    mosaics: bool = True,
    mosaic_params: MosaicParams | None = None,
) -> Path:
    """Write ``out_dir/report.html`` (and its ``thumbs/``, ``mosaics/``) from the run folder."""
    run = load_run(out_dir, heading_deg, column_names, soffit_m)
    sheets = write_mosaics(run, mosaic_params) if mosaics else {}
    s = run.summary
    title = f"Bridge inspection report: {s.world or 'robot run'}"
    parts = [
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{_e(title)}</title>",
        f"<style>{_CSS}</style></head><body>",
        f"<h1>{_e(title)}</h1>",
        summary_table(run),
        "".join(f"<p class='note'>{_e(n)}</p>" for n in run.notes),
        "<div class='top'><div>",
        "<h2 id='coverage'>Coverage per face</h2>",
        coverage_table(run, sheets) if run.faces else "<p>No column was mapped.</p>",
        "<p class='note'>Coverage: share of the face area imaged at the target GSD within "
        f"{math.degrees(run.params.max_view_angle_rad):.0f}° of the face normal, against the "
        "mapped box's face (true face: the simulated world's). Rows: green complete, amber "
        "partial, red none.</p>",
        missed_tables(run),
        view_plan_table(run),
        "</div><div>",
        "<h2 id='map'>Map</h2>",
        map_svg(run, MAP_SIZE_PX, GOOD_SHARE),
        _GLANCE,
        "</div></div>",
        "<h2 id='faces'>Faces: mosaic sheets and images</h2>",
        "<p class='note'>Sheets: the face as seen from outside, left to right, floor at the "
        "bottom; green outline: imaged at the target GSD; hatched: no image. Click a sheet or "
        "an image for the full file.</p>",
    ]
    if not run.records:
        parts.append("<p>No images were taken.</p>")
    for col in run.columns:
        faces = [f for f in run.faces if f.column_id == col.id]
        name = faces[0].column_name if faces else f"C{col.id:02d}"
        parts.append(
            f"<h3>Column {_e(name)} <span class='note'>(mission C{col.id:02d})</span></h3>"
        )
        parts += [face_section(run, f, sheets.get(f.key)) for f in faces]
    parts.append(orphan_images(run))
    glance = sheets_at_a_glance(run)  # after the face sections: they made the previews
    parts[parts.index(_GLANCE)] = glance
    parts += [
        "<h2 id='time'>Where the robot's time went</h2>",
        time_table(s),
        "<h2 id='events'>Mission events</h2>",
        events_table(s),
        "</body></html>",
    ]
    path = Path(out_dir) / "report.html"
    write_text_atomic(path, "\n".join(parts))
    return path
