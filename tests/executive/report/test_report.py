"""report.html from hand-made run folders: face names, the bridge's column ids, what was missed,
skipped or never mapped, an interrupted run, SLAM internals left out, the page's weight."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from benchmarks.report_screenshot import chromium_binary, screenshot, synthetic_run
from executive.cli import main
from executive.report.inspection import axis_name, compass_name, load_run, parse_column_names
from executive.report.mosaic import write_thumbnail
from executive.report.page import map_svg, write_report

K_DICT = {"fx": 554.2562, "fy": 554.2562, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480}


def test_compass_names_follow_the_map_heading() -> None:
    normals = [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)]  # faces 0..3 of a yaw-0 box
    # start heading north: map +x is N, its left (+y) is W
    assert [compass_name(n, 0.0)[0] for n in normals] == ["N", "W", "S", "E"]
    # start heading east (90 deg): +x E, +y (left of east) N
    assert [compass_name(n, 90.0)[0] for n in normals] == ["E", "N", "W", "S"]
    name, bearing = compass_name((math.cos(0.3), math.sin(0.3)), 90.0)
    assert name == "E" and bearing == pytest.approx(90.0 - math.degrees(0.3))


def test_axis_names_against_the_deck() -> None:
    deck = math.pi / 2  # deck runs along map +y
    assert axis_name((0.0, 1.0), deck) == "along axis, +"
    assert axis_name((0.0, -1.0), deck) == "along axis, −"
    assert axis_name((-1.0, 0.0), deck) == "across axis, left"
    assert axis_name((1.0, 0.0), deck) == "across axis, right"


def test_column_names_from_a_user_list() -> None:
    assert parse_column_names("1=P3, 2=P4") == {1: "P3", 2: "P4"}
    with pytest.raises(ValueError, match="'x=P1'"):
        parse_column_names("x=P1")


def _folder(tmp_path: Path, summary: dict, columns: list[dict]) -> Path:
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    (tmp_path / "map.json").write_text(json.dumps({"columns": columns}))
    return tmp_path


def _col(i: int, x: float, y: float, faces_done: list[int], height: float = 2.0) -> dict:
    return {
        "id": i,
        "center": [x, y],
        "size": [1.0, 1.0],
        "yaw": 0.0,
        "height": height,
        "n_points": 40,
        "faces_done": faces_done,
    }


# viaduct_2's columns C1 (3, -2.5) and C2 (3, 2.5); the robot started at world (-1.5, 0)
VIADUCT_2 = {
    "world": "viaduct_2",
    "map_to_world": [-1.5, 0.0, 0.0],
    "true_columns": [
        {"id": "C1", "x": 3.0, "y": -2.5, "width": 1.0, "depth": 1.0, "yaw_rad": 0.0},
        {"id": "C2", "x": 3.0, "y": 2.5, "width": 1.0, "depth": 1.0, "yaw_rad": 0.0},
    ],
}


def test_missed_skipped_and_unmapped_from_a_hand_made_summary(tmp_path: Path) -> None:
    summary = {
        **VIADUCT_2,
        "outcome": "timeout",
        "faces_done": [[1, 0], [1, 1]],
        "faces_skipped": [[1, 2]],
        "nav_failures": 2,
        "timeline": [
            {"t": 40.0, "kind": "navigation", "text": "C1 f2: no_progress"},
            {
                "t": 55.0,
                "kind": "skip",
                "text": "column 1 face 2 skipped: tracking lost 3 times there",
            },
            {"t": 60.0, "kind": "navigation", "text": "C1 f3: goal blocked"},
            {
                "t": 61.0,
                "kind": "slam",
                "text": "compass correction: map turned, robot moved 0.03 m",
            },
        ],
    }
    # mapped column 1 sits on C1 (map (4.5, -2.5)); column 7 is far from every true column
    folder = _folder(tmp_path, summary, [_col(1, 4.52, -2.46, [0, 1]), _col(7, 10.0, 0.0, [])])
    run = load_run(folder)
    assert run.matches == {1: "C1"} and [t.id for t in run.unmapped] == ["C2"]
    assert run.unmatched_mapped == [7]
    f = {(x.column_id, x.face): x for x in run.faces}
    assert [f[(1, i)].status for i in range(4)] == ["done", "done", "skipped", "open"]
    assert f[(1, 2)].reasons == [
        "navigation failed at t = 40 s: no_progress",
        "skipped at t = 55 s: tracking lost 3 times there",
    ]
    # in the simulator the deck's yaw names faces against the bridge axis (viaduct_2: yaw 0)
    assert f[(1, 0)].axis_label == "along axis, +" and f[(1, 1)].axis_label == "across axis, left"
    page = write_report(folder).read_text()
    missed = page[page.index("id='missed'") : page.index("id='map'")]
    rows = re.findall(
        r"<tr class=''><td>(.*?)</td><td>(.*?)</td><td>(.*?)</td><td>(.*?)</td>", missed
    )
    by_face = {(r[0], r[1]): (r[2], r[3]) for r in rows}
    assert by_face[("C1", "S (along axis, −)")] == (
        "skipped",
        "navigation failed at t = 40 s: no_progress; skipped at t = 55 s: tracking lost 3 times there",
    )
    what, why = by_face[("C1", "E (across axis, right)")]
    assert what == "not imaged" and why == (
        "mission ended (timeout) before this face; navigation failed at t = 60 s: goal blocked"
    )
    assert "Columns never mapped" in missed and "<td>C2</td><td>3.00, 2.50</td>" in missed
    assert "false positives?): C07." in missed
    # SLAM corrections stay out of the events, with a count
    events = page[page.index("id='events'") :]
    assert "compass correction" not in events and "1 SLAM map corrections left out" in events
    assert "no_progress" in events


def test_bridge_ids_and_true_coverage_in_the_coverage_table(tmp_path: Path) -> None:
    # one straight-on image of C1's west face (-x in world and map) from 1 m at 0.4 m height
    T = np.eye(4)
    T[:3, :3] = [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]
    T[:3, 3] = (3.0, -2.5, 0.4)  # map frame: face x = 4.0
    Tw = T.copy()
    Tw[0, 3] -= 1.5
    (tmp_path / "images" / "C01").mkdir(parents=True)
    cv2.imwrite(str(tmp_path / "images/C01/f2_000.png"), np.full((480, 640, 3), 128, np.uint8))
    rec = {
        "image": "images/C01/f2_000.png",
        "column": 1,
        "face": 2,
        "t": 5.0,
        "pose": [3.0, -2.5, 0.0],
        "T_map_cam": T.ravel().tolist(),
        "T_world_cam": Tw.ravel().tolist(),
        "intrinsics": K_DICT,
    }
    (tmp_path / "captures.jsonl").write_text(json.dumps(rec) + "\n")
    summary = {**VIADUCT_2, "outcome": "completed", "faces_done": [[1, 2]]}
    folder = _folder(tmp_path, summary, [_col(1, 4.5, -2.5, [2], height=3.1)])
    run = load_run(folder, heading_deg=90.0)
    west = next(x for x in run.faces if x.face == 2)
    assert west.column_name == "C1" and west.compass == "W"
    assert west.true_surface is not None and west.true_surface.face == 2
    # viaduct_2's C1 carries a cap beam: its true face is 4.0 - 0.9 = 3.1 m high
    assert west.true_surface.height_m == pytest.approx(3.1)
    # 1 m straight on, f = 554: 1.80 mm per pixel; the image spans 0.866 m of height
    assert west.coverage is not None and west.coverage.gsd_min_m * 1e3 == pytest.approx(
        1.80, abs=0.01
    )
    assert west.images[0].gsd_mm == pytest.approx(1.80, abs=0.05)
    assert west.true_coverage is not None
    assert west.true_coverage.covered == pytest.approx(west.coverage.covered, abs=0.02)
    page = write_report(folder, heading_deg=90.0).read_text()
    assert (
        "<a href='#C01_f2'>W</a></td><td>along axis, −</td>" in page and "true face (sim)" in page
    )
    assert "mosaics/C01_f2.jpg" in page and (tmp_path / "mosaics/C01_f2.jpg").exists()
    assert "Bearings take the robot" not in page  # the heading was given
    # 240 px - 2 px margin above the centre at f = 554 reach 0.429 m above the camera: cells up
    # to 0.85 m of the 3.1 m face (17 of 62 rows) at 1.8 mm/px, the full width
    assert west.coverage.covered == pytest.approx(17 / 62)
    assert (
        "<td>C1</td><td>W 27 %</td><td>partly imaged</td><td>imaged at ≤ 2 mm/px up to "
        "0.85–0.85 m of 3.10 m; the mission reported no failure there</td>"
    ) in page


def test_images_of_dropped_columns_and_damaged_records_stay_on_the_page(tmp_path: Path) -> None:
    (tmp_path / "images" / "C09").mkdir(parents=True)
    cv2.imwrite(str(tmp_path / "images/C09/f0_000.png"), np.full((48, 64, 3), 90, np.uint8))
    recs = [
        {"image": "images/C09/f0_000.png", "column": 9, "face": 0, "t": 3.0, "pose": [0, 0, 0]},
        {"image": "images/C01/f2_000.png", "column": 1, "face": 2, "T_map_cam": [1.0] * 15},
    ]
    (tmp_path / "captures.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    folder = _folder(tmp_path, {"outcome": "completed"}, [_col(1, 4.5, -2.5, [2])])
    run = load_run(folder)
    assert run.views_map[1] is None  # 15 numbers are no pose
    page = write_report(folder).read_text()
    assert "Images of columns no longer in the map (C09)" in page
    assert "href='images/C09/f0_000.png'" in page and (folder / "thumbs/C09_f0_000.jpg").exists()
    assert "href='images/C01/f2_000.png'>(missing)</a>" in page  # listed, though unreadable


def test_interrupted_run_lists_open_faces_and_unmapped_columns(tmp_path: Path) -> None:
    summary = {**VIADUCT_2, "outcome": "interrupted", "images": 0, "faces_done": []}
    folder = _folder(tmp_path, summary, [_col(1, 4.5, -2.5, [])])
    page = write_report(folder).read_text()
    assert "No images were taken." in page
    assert page.count("<td>not imaged</td>") == 4
    assert "mission ended (interrupted) before this face" in page
    assert "<td>C2</td>" in page[page.index("Columns never mapped") :]


def test_map_has_grid_scale_bar_ids_and_face_labels(tmp_path: Path) -> None:
    summary = {"outcome": "completed", "path": [[0.0, 0.0, 0.0, 0.0], [1.0, 3.0, 0.0, 0.0]]}
    run = load_run(_folder(tmp_path, summary, [_col(3, 4.0, 0.0, [])]), heading_deg=0.0)
    svg = map_svg(run, size_px=400)
    # path (0, 0)-(3, 0), box x 3.5..4.5, y -0.5..0.5, 1.5 m margins: x -1.5..6, y -2..2;
    # 1 m grid: 8 + 5 lines; 400 px / 7.5 m = 53 px per metre: a 1 m scale bar
    assert ">1 m</text>" in svg and svg.count('stroke="#e4e4e4"') == 13
    assert ">C03</text>" in svg and ">N</text>" in svg and "<polyline" in svg
    for label in ("N", "W", "S", "E"):  # one per face, and the north arrow's N
        assert svg.count(f">{label}</text>") >= 1


def page_bytes(html_path: Path) -> tuple[int, list[Path]]:
    """Bytes a browser loads for the page: the html and every ``src`` it names."""
    text = html_path.read_text()
    srcs = [html_path.parent / s for s in re.findall(r"src='([^']+)'", text)]
    return len(text.encode()) + sum(p.stat().st_size for p in srcs), srcs


@pytest.mark.slow
def test_viaduct6_sized_page_stays_small_and_links_full_images(tmp_path: Path) -> None:
    folder = synthetic_run(tmp_path)
    images_bytes = sum(p.stat().st_size for p in (folder / "images").rglob("*.png"))
    page = write_report(folder)
    total, srcs = page_bytes(page)
    assert total < 5_000_000 and images_bytes > 2 * total
    assert not any("images/" in p.as_posix() for p in srcs)  # full images are links only
    html = page.read_text()
    assert html.count("href='images/") == 72 and html.count("href='mosaics/") >= 24
    assert not re.search(r"(src|href)='(/|file:|\.\.)", html)  # relative links only
    thumbs = list((folder / "thumbs").glob("C*_f*_*.jpg"))
    assert len(thumbs) == 72
    for t in thumbs:
        img = cv2.imread(str(t))
        assert img.shape[1] == 240 and t.stat().st_size < 40_000
    assert len(list((folder / "mosaics").glob("*.jpg"))) == 24


@pytest.mark.slow
@pytest.mark.skipif(chromium_binary() is None, reason="needs chromium (apt-get install chromium)")
def test_headless_chromium_renders_the_page(tmp_path: Path) -> None:
    folder = synthetic_run(tmp_path)
    html = write_report(folder)
    png = tmp_path / "shot.png"
    version = screenshot(html, png, (1400, 2000))
    shot = cv2.imread(str(png))
    assert "Chromium" in version and shot.shape == (2000, 1400, 3)
    # the page is drawn, not blank: the coverage rows' amber and the sheets' hatching show
    amber = np.all(np.abs(shot.astype(int) - (0xD8, 0xF0, 0xFD)) <= 2, axis=2).mean()
    assert amber > 0.01 and shot.std() > 20


def test_thumbnails_are_small_and_kept_while_fresh(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    img = cv2.resize(rng.integers(0, 255, (27, 48, 3), dtype=np.uint8), (1920, 1080))
    src, dst = tmp_path / "a.png", tmp_path / "thumbs" / "a.jpg"
    cv2.imwrite(str(src), img)
    assert write_thumbnail(src, dst)
    small = cv2.imread(str(dst))
    assert small.shape == (135, 240, 3) and dst.stat().st_size < 20_000
    stamp = dst.stat().st_mtime_ns
    assert write_thumbnail(src, dst) and dst.stat().st_mtime_ns == stamp  # not redone
    assert not write_thumbnail(tmp_path / "missing.png", tmp_path / "thumbs" / "m.jpg")


def test_report_command_rebuilds_and_refuses_bad_folders(tmp_path: Path, capsys) -> None:
    (tmp_path / "run").mkdir()
    folder = _folder(tmp_path / "run", {"outcome": "completed"}, [])
    assert main(["report", str(folder), "--heading-deg", "45"]) == 0
    assert (folder / "report.html").exists() and "report.html" in capsys.readouterr().out
    assert main(["report", str(tmp_path / "nothing")]) == 2
    assert "not a run folder" in capsys.readouterr().err
    assert main(["report", str(folder), "--column-ids", "one=P1"]) == 2


def test_missing_summary_is_reported(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="summary.json"):
        write_report(tmp_path)


def test_view_plans_are_listed_with_what_they_could_not_reach(tmp_path: Path) -> None:
    plan = {
        "column": 1,
        "face": 0,
        "face_height_m": 3.1,
        "height_source": "structure above",
        "face_width_m": 1.0,
        "tilt_head": True,
        "views": 5,
        "poses": 3,
        "predicted_coverage": 0.565,
        "predicted_fine": 0.97,
        "unreachable": 0.435,
        "blocked": 0.0,
        "reason": "above the optics' reach",
        "unreachable_above_m": 1.75,
        "taken": 4,
        "missed": 1,
    }
    summary = {**VIADUCT_2, "outcome": "completed", "faces_done": [[1, 0]], "view_plans": [plan]}
    folder = _folder(tmp_path, summary, [_col(1, 4.5, -2.5, [0], height=3.1)])
    page = write_report(folder).read_text()
    plans = page[page.index("id='plans'") : page.index("id='map'")]
    cells = re.findall(r"<td>(.*?)</td>", plans)
    assert cells[:8] == [
        "C1",
        run_label(folder, 1, 0),
        "5 / 3",
        "4 / 1",
        "56 %",
        "3.10 m (structure above)",
        "yes",
        "44 % above 1.75 m; above the optics&#x27; reach",
    ]
    (tmp_path / "b").mkdir()
    bare = {**VIADUCT_2, "outcome": "completed"}
    no_plans = _folder(tmp_path / "b", bare, [_col(1, 4.5, -2.5, [])])
    assert "id='plans'" not in write_report(no_plans).read_text()


def run_label(folder: Path, column: int, face: int) -> str:
    return next(f.label for f in load_run(folder).faces if (f.column_id, f.face) == (column, face))
