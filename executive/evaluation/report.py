"""results.md and the published docs/results/evaluation.md, generated from ``results.json``.

Every table puts the paper's number (Meng et al. 2025, docs/architecture.md) beside ours; a figure
the runs did not record prints as "—" with the reason, never as a guess. A published page says
which command, commit and machine made it, so a figure can always be traced and re-made.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from executive.io.provenance import git_commit, machine

ROOT = Path(__file__).resolve().parents[2]
RESULTS_DIR = ROOT / "docs" / "results"
"""Where ``bridge-inspect eval --publish`` writes evaluation.md and evaluation.json."""

PAPER_TABLE5 = {
    "low": [0.70, 0.65, 0.55, 0.30, 0.20, 0.05],
    "high": [1.0, 1.0, 0.90, 0.65, 0.45, 0.20],
}
"""Synthetic mission, column-wise success rates best to worst, 25 cm / 50 cm."""
PAPER_TABLE6 = {"low": [0.25, 0.0], "high": [0.64, 0.04]}
"""Laboratory mission (1/3 scale), 12.5 cm / 25 cm."""
PAPER_TABLE1 = {"ate_rmse_m": 0.026, "ate_mean_m": 0.023}
"""ORB-SLAM3 RGB-D on the synthetic benchmark."""
PAPER_TABLE2 = {"mean_m": 0.027, "within_5cm": 0.7642}
"""ORB-SLAM3 RGB-D cloud-to-mesh distance (share of "valid" points)."""
PAPER_TABLE3 = {
    "column": 0.9019,
    "beam": 0.9233,
    "slab": 0.7478,
    "nonbridge": 0.8150,
    "nonstructural": 0.8327,
    "rail": 0.0011,
    "sleeper": 0.0,
}
"""DeepLabV2-ResNet-50 pixel accuracy per class."""
PAPER_TABLE4 = {"segmentation_ms": 523.6, "seg_plus_slam_ms": 601.3}
"""Jetson TX2, ms per frame."""


def _pct(x: Any) -> str:
    return "—" if x is None else f"{100 * float(x):.1f} %"


def _num(x: Any, fmt: str = "{:.3f}") -> str:
    return "—" if x is None else fmt.format(float(x))


def _table5(w: dict[str, Any], lab: bool) -> list[str]:
    t5 = w["table5"]
    paper = PAPER_TABLE6 if lab else PAPER_TABLE5
    lo, hi = (100 * t for t in t5["tolerances_m"])
    name = "Table 6 (laboratory)" if lab else "Table 5"
    lines = [
        f"Column-wise success rate, sorted best to worst, over {w['attempts']} attempts "
        f"({_outcomes(w)}; goal tolerance {lo:g} cm / {hi:g} cm; paper: {name}).",
        "",
        f"| columns | ours {lo:g} cm | paper {lo:g} cm | ours {hi:g} cm | paper {hi:g} cm |",
        "|---|---|---|---|---|",
    ]
    for k in range(max(len(t5["low"]), len(paper["low"]))):
        ours_lo = t5["low"][k] if k < len(t5["low"]) else None
        ours_hi = t5["high"][k] if k < len(t5["high"]) else None
        p_lo = paper["low"][k] if k < len(paper["low"]) else None
        p_hi = paper["high"][k] if k < len(paper["high"]) else None
        lines.append(
            f"| {k + 1} | {_pct(ours_lo)} | {_pct(p_lo)} | {_pct(ours_hi)} | {_pct(p_hi)} |"
        )
    return lines


def _outcomes(w: dict[str, Any]) -> str:
    """``completed ×3, timeout ×1, crashed ×1``: how the attempts ended."""
    counts: dict[str, int] = {}
    for r in w["runs"]:
        key = str(r["mission"].get("outcome"))
        counts[key] = counts.get(key, 0) + 1
    if w["failed"]:
        counts["no summary"] = len(w["failed"])
    return ", ".join(f"{k} ×{n}" for k, n in counts.items()) or "none ran"


def _missing(w: dict[str, Any], table: str) -> str:
    reasons = sorted({r["missing"][table] for r in w["runs"] if table in r.get("missing", {})})
    return f" (missing: {'; '.join(reasons)})" if reasons else ""


def _coverage(w: dict[str, Any]) -> list[str]:
    """Inspection coverage of the true faces by each run's images (issue 26's figures), when
    the runs were scored for it."""
    scored = [(r, r.get("coverage")) for r in w["runs"]]
    scored = [(r, c) for r, c in scored if c and c.get("faces")]
    if not scored:
        return []
    p = scored[0][1]["params"]
    lines = [
        "",
        f"Inspection coverage of the {scored[0][1]['faces']} true faces, each from the floor to "
        f"the underside of the cap: the share of its area imaged at <= {p['target_gsd_mm']:g} "
        f"mm/px within {p['max_view_angle_deg']:g} deg of its normal, and of its bottom "
        f"{p['fine_height_m']:g} m at <= {p['fine_gsd_mm']:g} mm/px ('fine').",
        "",
        "| run | images | face area covered | worst face | faces >= 95 % | bottom fine (mean) "
        "| faces fine >= 95 % |",
        "|---|---|---|---|---|---|---|",
    ]
    for r, c in scored:
        lines.append(
            f"| {Path(r['run']).name} | {c['images']} | {_pct(c['covered_area_share'])} | "
            f"{_pct(c['covered_min'])} | {c['faces_at_95']} of {c['faces']} | "
            f"{_pct(c['fine_covered_mean'])} | {c['faces_fine_at_95']} of {c['faces']} |"
        )
    m = w.get("coverage") or {}
    if len(scored) > 1 and m.get("covered_area_share") is not None:
        lines.append(
            f"| mean of {len(scored)} | | {_pct(m['covered_area_share'])} | "
            f"{_pct(m['covered_min'])} | {_num(m['faces_at_95'], '{:.1f}')} | "
            f"{_pct(m['fine_covered_mean'])} | {_num(m['faces_fine_at_95'], '{:.1f}')} |"
        )
    return lines


def world_markdown(name: str, w: dict[str, Any], lab: bool) -> str:
    """The tables of one world."""
    t1, t2, t3, t4, m = w["table1"], w["table2"], w["table3"], w["table4"], w["mission"]
    lines = [
        f"### {name} ({w['world_name']}, {w['n_columns']} columns, stand-off {w['standoff_m']} m)",
        "",
    ]
    lines += _table5(w, lab)
    lines += [
        "",
        "| figure | ours | paper |",
        "|---|---|---|",
        f"| Table 1: ATE RMSE (m) | {_num(t1['ate_rmse_m'])} | {PAPER_TABLE1['ate_rmse_m']} |",
        f"| Table 1: ATE mean (m) | {_num(t1['ate_mean_m'])} | {PAPER_TABLE1['ate_mean_m']} |",
        f"| Table 1: ATE RMSE without alignment (drift, m) | {_num(t1.get('ate_rmse_unaligned_m'))} | — |",
        f"| Table 1: RPE RMSE over 1 s (m) | {_num(t1['rpe_rmse_m'])} | — |",
        f"| Table 2: map points to true surface, mean (m) | {_num(t2['mean_m'])} | {PAPER_TABLE2['mean_m']} |",
        f"| Table 2: std (m) | {_num(t2['std_m'])} | — |",
        f"| Table 2: share within 5 cm | {_pct(t2['within_5cm'])} | {_pct(PAPER_TABLE2['within_5cm'])} |",
        f"| Table 4: segmentation (ms/frame) | {_num(t4['segmentation_ms'], '{:.1f}')} | {PAPER_TABLE4['segmentation_ms']} (TX2) |",
        f"| Table 4: segmentation + SLAM (ms/frame) | {_num(t4['seg_plus_slam_ms'], '{:.1f}')} | {PAPER_TABLE4['seg_plus_slam_ms']} (TX2) |",
        f"| Table 4: whole tick (ms) | {_num(t4['tick_ms'], '{:.1f}')} | — |",
        f"| mission sim time (s) | {_num(m['sim_time_s'], '{:.0f}')} | — |",
        f"| kinematic lower bound (s) | {_num(m['lower_bound_s'], '{:.0f}')} | — |",
        f"| sim time / lower bound (completed missions) | {_num(m['time_over_bound'], '{:.2f}')} | — |",
        f"| wall time (s) | {_num(m['wall_time_s'], '{:.0f}')} | — |",
        f"| real-time factor | {_num(m['real_time_factor'], '{:.2f}')} | — |",
        f"| collisions per mission | {_num(m['collisions'], '{:.1f}')} | — |",
    ]
    notes = [f"Table {n}{_missing(w, f'table{n}')}" for n in (1, 2, 4) if _missing(w, f"table{n}")]
    if notes:
        lines += ["", "Not recorded by the runs: " + "; ".join(notes) + "."]
    seg = ", ".join(w.get("segmenters", [])) or "unknown"
    note = " — ground-truth labels, not a model" if seg == "oracle" else ""
    lines += [
        "",
        f"Table 3: segmentation pixel accuracy on the frames the missions saw "
        f"(segmenter: {seg}{note})",
        "",
    ]
    if t3 is None:
        lines.append("— (the runs recorded no segmentation confusion matrix)")
    else:
        lines += ["| class | ours | paper |", "|---|---|---|"]
        for cls, paper in PAPER_TABLE3.items():
            lines.append(f"| {cls} | {_pct(t3['pixel_accuracy'].get(cls))} | {_pct(paper)} |")
    lines += _coverage(w)
    lines += [
        "",
        "Per mission:",
        "",
        "| run | outcome | sim s | bound s | wall s | collisions | images | message |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in w["runs"]:
        mm = r["mission"]
        lines.append(
            f"| {Path(r['run']).name} (seed {mm['seed']}) | {mm['outcome']} | "
            f"{_num(mm['sim_time_s'], '{:.0f}')} | {_num(mm['lower_bound_s'], '{:.0f}')} | "
            f"{_num(mm['wall_time_s'], '{:.0f}')} | {mm['collisions']} | {mm['images']} | "
            f"{(mm.get('message') or '').replace('|', '/')} |"
        )
    for f in w["failed"]:
        lines.append(f"| {Path(f['run']).name} | no summary | | | | | | {f['error']} |")
    return "\n".join(lines)


def results_markdown(results: dict[str, Any]) -> str:
    """The whole results.md."""
    camp = results.get("campaign", {})
    lines = ["## Evaluation results", ""]
    if camp.get("command"):
        lines += ["Made with:", "", "```", camp["command"], "```", ""]
    return "\n".join(lines) + "\n" + _campaign_body(results)


def _campaign_body(results: dict[str, Any]) -> str:
    """The campaign's wall time and every world's tables."""
    camp = results.get("campaign", {})
    lines: list[str] = []
    if camp.get("wall_time_s") is not None:
        lines.append(
            f"Campaign wall time {camp['wall_time_s'] / 60:.1f} min with {camp.get('jobs')} "
            f"job(s) on {camp.get('cpu_count')} CPU(s)."
        )
        lines.append("")
    for name, w in results["worlds"].items():
        lines += [world_markdown(name, w, bool(results.get("lab"))), ""]
    return "\n".join(lines)


def provenance() -> dict[str, Any]:
    """``{"commit", "machine"}`` of this process, for a campaign record (results.json)."""
    return {"commit": git_commit(short=True), "machine": machine()}


def published_markdown(results: dict[str, Any], results_json: str) -> str:
    """docs/results/evaluation.md: how the figures were made (command, commit, machine), then
    results.md's tables. The campaign's own commit and machine are used when results.json
    recorded them; otherwise the page says it was published from this checkout."""
    camp = results.get("campaign", {})
    now = provenance()
    if camp.get("commit"):
        commit = f"recorded at commit `{camp['commit']}`"
    else:
        commit = f"published at commit `{now['commit'] or 'unknown'}` (the runs recorded none)"
    where = camp.get("machine") or f"{now['machine']} (the machine that published it)"
    lines = [
        "# Results: evaluation campaigns",
        "",
        "Generated by `bridge-inspect eval --publish "
        f"{results_json}`; do not edit by hand (re-run the command below, then publish).",
        "How the tables are scored: [../evaluation.md](../evaluation.md).",
        "",
        f"- command: `{camp.get('command') or 'not recorded'}`",
        f"- commit: {commit}",
        f"- machine: {where}",
        "",
    ]
    return "\n".join(lines) + _campaign_body(results).rstrip() + "\n"


def _portable(value: Any, root: Path) -> Any:
    """``value`` with the machine's absolute paths taken out, for a page that is committed: a
    path under ``root`` (the working directory) becomes relative to it, any other absolute
    path keeps its file name only, and ``root/`` is dropped inside longer text (a command)."""
    prefix = str(root).rstrip("/") + "/"
    if isinstance(value, dict):
        return {k: _portable(v, root) for k, v in value.items()}
    if isinstance(value, list):
        return [_portable(v, root) for v in value]
    if isinstance(value, str):
        if value.startswith(prefix):
            return value[len(prefix) :]
        if value.startswith("/") and " " not in value:
            return Path(value).name
        return value.replace(prefix, "")
    return value


def publish(results_json: Path, out_dir: Path | None = None) -> tuple[Path, Path]:
    """Write ``evaluation.md`` and ``evaluation.json`` into ``out_dir`` (default
    ``RESULTS_DIR``) from a campaign's results.json, atomically; the JSON gains the commit it
    was published at."""
    from executive.io.atomic import write_text_atomic

    out_dir = RESULTS_DIR if out_dir is None else out_dir
    try:
        results = json.loads(Path(results_json).read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{results_json}: not JSON ({exc})") from None
    if not isinstance(results, dict) or "worlds" not in results:
        raise ValueError(f"{results_json}: not an eval results.json (no 'worlds')")
    results = _portable(results, Path.cwd())
    camp = results.setdefault("campaign", {})
    camp.setdefault("published_at_commit", git_commit(short=True))
    out_dir.mkdir(parents=True, exist_ok=True)
    md, js = out_dir / "evaluation.md", out_dir / "evaluation.json"
    write_text_atomic(md, published_markdown(results, _portable(str(results_json), Path.cwd())))
    write_text_atomic(js, json.dumps(results, indent=1) + "\n")
    return md, js
