"""sim.generate and sim.reachability: deterministic worlds inside the documented ranges, honest reachability labels
(hand-made walled-off face), the ``sim generate`` command, and (slow) a mission on a cramped
generated world scored by the generalisation benchmark."""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np
import pytest

from benchmarks import generalization as G
from executive.cli import main
from sim.generate import Ranges, generate_world, world_yaml
from sim.geometry import polygon_gap, rect_corners
from sim.reachability import WORKSPACE_MARGIN_M, face_reachability, read_reachability
from sim.world import column_footprint, load_world, parse_world

RADIUS = {"burger": 0.10, "waffle_pi": 0.15}


def _write(tmp_path: Path, data: dict, name: str = "w.yaml") -> Path:
    p = tmp_path / name
    p.write_text(world_yaml(data), encoding="utf-8")
    return p


def test_same_seed_same_world_other_seed_other_world() -> None:
    a, b = world_yaml(generate_world(7)), world_yaml(generate_world(7))
    assert a == b
    assert world_yaml(generate_world(8)) != a
    assert world_yaml(generate_world(7, lab=True)) != a


def _check_ranges(world, data: dict, R: Ranges) -> None:
    reach = data["reachability"]
    model, s = data["robot"]["model"], reach["standoff_m"]
    assert model in R.robots and reach["robot"] == model
    assert R.standoff_m[0] - 1e-9 <= s <= R.standoff_m[1] + 1e-9
    assert R.columns[0] <= len(world.columns) <= R.columns[1]
    assert R.soffit_m[0] <= world.deck.soffit <= R.soffit_m[1]
    polys = []
    for c in world.columns:
        for side in (c.width, c.depth):
            assert R.section_m[0] <= side <= R.section_m[1]
        assert max(c.width, c.depth) / min(c.width, c.depth) <= R.max_aspect + 0.05
        polys.append(column_footprint(c))
        if c.round:  # quadrants along the robot's start heading (the mission's map axes)
            assert c.width == c.depth
            assert math.cos(c.yaw_rad - world.robot.yaw_rad) == pytest.approx(1.0, abs=1e-4)
            continue
        skew = math.degrees(c.yaw_rad - world.deck.yaw_rad)
        skew = (skew + 180.0) % 360.0 - 180.0
        assert min(abs(skew), 180.0 - abs(skew)) <= R.skew_deg[1] + 0.15
    min_gap = 2 * RADIUS[model] + 2 * s
    for i in range(len(polys)):
        for j in range(i):
            assert polygon_gap(polys[i], polys[j]) >= min_gap - 0.01, (world.name, i, j)
    for beam in world.beams:
        assert world.deck.soffit - beam.depth >= min(1.0, world.deck.soffit - R.beam_depth_m[0])
        assert beam.depth >= R.beam_depth_m[0] - 1e-9
    assert len(world.clutter) <= R.clutter[1] + R.walls[1]
    assert world.camera.rate_hz == R.camera_rate_hz
    faces = reach["per_face"]
    assert len(faces) == reach["faces"] == 4 * len(world.columns)
    assert reach["reachable_faces"] == sum(f["reachable"] for f in faces) >= 1
    assert all(f["reachable"] == (f["why"] == "") for f in faces)


def test_fifty_seeds_load_and_stay_in_the_documented_ranges(tmp_path: Path) -> None:
    layouts, models, shapes = set(), set(), []
    for seed in range(50):
        data = generate_world(seed)
        world = load_world(_write(tmp_path, data, f"gen-{seed}.yaml"))
        _check_ranges(world, data, Ranges())
        layouts.add(data["reachability"]["generator"]["layout"])
        models.add(world.robot.model)
        shapes += [c.round for c in world.columns]
    assert layouts == {"one_row", "two_rows", "irregular"} and models == {"burger", "waffle_pi"}
    assert 0.2 <= np.mean(shapes) <= 0.4  # round sections with p 0.3


def test_lab_worlds_are_slender_low_and_waffle_pi(tmp_path: Path) -> None:
    for seed in range(8):
        data = generate_world(seed, lab=True)
        world = load_world(_write(tmp_path, data))
        _check_ranges(world, data, Ranges.lab())
        assert world.robot.model == "waffle_pi" and data["reachability"]["standoff_m"] == 0.4
        assert all(max(c.width, c.depth) <= 0.4 for c in world.columns)
        assert 1.8 <= world.deck.soffit <= 2.2 and world.beams
        assert world.camera.rate_hz == 15.0 and world.name == f"lab-{seed}"


def test_fixed_robot_and_standoff_and_range_overrides() -> None:
    data = generate_world(3, robot="waffle_pi", standoff_m=0.7, columns=(2, 3))
    assert data["robot"]["model"] == "waffle_pi" and data["reachability"]["standoff_m"] == 0.7
    assert 2 <= len(data["bridge"]["columns"]) <= 3
    with pytest.raises(ValueError, match="unknown range 'colums'"):
        generate_world(3, colums=(2, 3))
    with pytest.raises(ValueError, match=r"Ranges.columns \(5, 2\): low is above high"):
        generate_world(3, columns=(5, 2))
    with pytest.raises(ValueError, match="--standoff 0.1"):
        generate_world(3, standoff_m=0.1)
    with pytest.raises(ValueError, match="--seed -1"):
        generate_world(-1)


# a hand-made world: column C1 (1 x 1 m at x = 3), the robot at the origin, stand-off 0.5 m, so
# the true goals are (4, 0) face 0, (3, 1) face 1, (2, 0) face 2, (3, -1) face 3
POCKET = """
name: pocket
bridge:
  deck: {x: 3.0, y: 0.0, length: 10.0, width: 7.0, soffit: 3.0}
  columns:
    - {id: C1, x: 3.0, y: 0.0, width: 1.0, depth: 1.0}
clutter:
%s
robot: {model: burger, x: 0.0, y: 0.0, yaw_deg: 0}
"""
# two side walls along the column's +-y faces, 7 cm from it, and an end wall 5 cm past their
# ends: face 0's goal (4, 0) is free (0.5 m from the column, 0.57 m from the side walls) but no
# gap into the pocket is as wide as the Burger (0.2 m)
SIDE_WALLS = [
    "  - {type: box, x: 3.7, y: 0.62, size: [2.2, 0.1, 1.0], label: nonbridge}",
    "  - {type: box, x: 3.7, y: -0.62, size: [2.2, 0.1, 1.0], label: nonbridge}",
]
END_WALL = "  - {type: box, x: 4.9, y: 0.0, size: [0.1, 1.34, 1.0], label: nonbridge}"


def _pocket(*clutter: str):
    return parse_world(POCKET % "\n".join(clutter), "pocket.yaml")


def test_a_walled_off_face_is_unreachable_and_the_others_are_not() -> None:
    labels = face_reachability(_pocket(*SIDE_WALLS, END_WALL), 0.5)
    assert [(f.face, f.reachable, f.why) for f in labels] == [
        (0, False, "no_path"),
        (1, True, ""),
        (2, True, ""),
        (3, True, ""),
    ]
    assert labels[0].clearance_m >= 0.45  # the goal itself is free: it is the walls that shut it
    assert labels[2].path_m == pytest.approx(2.0, abs=0.1)  # straight from (0, 0) to (2, 0)
    # the same pocket without its end wall is open
    open_pocket = face_reachability(_pocket(*SIDE_WALLS), 0.5)
    assert all(f.reachable for f in open_pocket)
    # a Waffle Pi (0.3 m wide) fits nowhere a Burger does not: same labels
    assert [
        f.reachable for f in face_reachability(_pocket(*SIDE_WALLS, END_WALL), 0.5, "waffle_pi")
    ] == [
        False,
        True,
        True,
        True,
    ]


def test_a_post_on_a_goal_puts_that_goal_in_collision() -> None:
    post = "  - {type: cylinder, x: 2.0, y: 0.08, radius: 0.05, height: 1.0, label: nonstructural}"
    labels = face_reachability(_pocket(post), 0.5)
    assert [(f.face, f.why) for f in labels] == [
        (0, ""),
        (1, ""),
        (2, "goal_in_collision"),
        (3, ""),
    ]
    # 0.25 m further off the goal the post leaves the Burger's centre room to stand there
    far = "  - {type: cylinder, x: 2.0, y: 0.33, radius: 0.05, height: 1.0, label: nonstructural}"
    assert face_reachability(_pocket(far), 0.5)[2].reachable


def test_labels_read_back_and_bad_labels_name_the_file(tmp_path: Path) -> None:
    data = generate_world(11)
    world = load_world(_write(tmp_path, data))
    reach = read_reachability(world)
    assert reach is not None and reach.standoff_m == data["reachability"]["standoff_m"]
    assert len(reach.reachable) == data["reachability"]["reachable_faces"]
    assert read_reachability(load_world("viaduct_2")) is None
    data["reachability"]["per_face"][0]["column"] = "C99"
    bad = load_world(_write(tmp_path, data, "bad.yaml"))
    with pytest.raises(ValueError, match=r"bad.yaml: reachability: .*'C99'"):
        read_reachability(bad)


def test_scenery_stays_outside_the_reachability_workspace() -> None:
    """The labels plan on the world's own bodies only: the simulator's scenery (embankments,
    buildings, trees) must lie beyond the deck footprint grown by the workspace margin."""
    from sim.scene import build_scene

    world = parse_world(world_yaml(generate_world(6)), "gen-6")
    d = world.deck
    c, s = math.cos(d.yaw_rad), math.sin(d.yaw_rad)
    half = np.array([d.length / 2, d.width / 2]) + WORKSPACE_MARGIN_M
    own = {(round(b.x, 3), round(b.y, 3)) for b in (*world.columns, *world.clutter)}
    scenery = [
        p
        for p in build_scene(world).primitives
        if (round(p.center[0], 3), round(p.center[1], 3)) not in own
    ]
    assert scenery
    for p in scenery:
        poly = rect_corners(p.center[0], p.center[1], p.size[0], p.size[1], p.yaw_rad)
        local = (poly - [d.x, d.y]) @ np.array([[c, -s], [s, c]])
        inside = np.all(np.abs(local) < half, axis=1)
        assert not inside.any(), p


def test_sim_generate_command(tmp_path: Path, capsys) -> None:
    out = tmp_path / "g.yaml"
    assert main(["sim", "generate", "--seed", "5", "--out", str(out), "--robot", "burger"]) == 0
    assert "faces reachable" in capsys.readouterr().out
    text = out.read_text(encoding="utf-8")
    assert text.startswith("# Generated by: bridge-inspect sim generate --seed 5 --robot burger\n")
    assert load_world(out).robot.model == "burger"
    assert text.split("\n", 1)[1] == world_yaml(generate_world(5, robot="burger"))
    assert main(["sim", "generate", "--seed", "6", "--out", str(out)]) == 2
    assert "exists (use --force" in capsys.readouterr().err
    assert out.read_text(encoding="utf-8") == text  # nothing lost
    assert main(["sim", "generate", "--seed", "6", "--out", str(out), "--force", "--lab"]) == 0
    assert load_world(out).name == "lab-6"


def test_benchmark_split_and_skip_reasons() -> None:

    assert not set(G.TUNING) & set(G.TEST) and len(G.TEST) >= 30
    assert G.parse_worlds("gen:100,lab:150,7") == ["gen:100", "lab:150", "gen:7"]
    with pytest.raises(ValueError, match="'x:1'"):
        G.parse_worlds("x:1")
    summary = {
        "faces_skipped": [[2, 1], [3, 0], [4, 2]],
        "timeline": [
            {"t": 1.0, "kind": "navigation", "text": "C2 f1: timeout"},
            {"t": 2.0, "kind": "skip", "text": "column 2 face 1 skipped"},
            {
                "t": 3.0,
                "kind": "skip",
                "text": "column 3 face 0 skipped: tracking lost 3 times there",
            },
        ],
    }
    from executive.io.summary import MissionSummary

    assert G.skip_reasons(MissionSummary.from_json(summary)) == [
        {"column": 2, "face": 1, "reason": "timeout", "source": "last navigation failure"},
        {"column": 3, "face": 0, "reason": "tracking lost 3 times there", "source": "skip event"},
        {"column": 4, "face": 2, "reason": "none recorded", "source": "none"},
    ]


def test_the_budget_follows_each_worlds_kinematic_bound(tmp_path: Path) -> None:
    # a fixed 300 s cut two 4-column worlds (bounds ~112 s) off at 2.7x; the budget is now
    # max(4 x bound, 120 s) per world: a small world is not left to wander, a large one runs
    assert G.budget_s(112.3) == 450.0 and G.budget_s(20.0) == 120.0
    assert G.budget_s(50.0, factor=2.0, minimum_s=0.0) == 100.0
    small = generate_world(5, columns=(2, 2), walls=(0, 0), clutter=(0, 0))
    large = generate_world(5, columns=(8, 8), walls=(0, 0), clutter=(0, 0))
    bounds = []
    for name, data in (("small", small), ("large", large)):
        world = load_world(_write(tmp_path, data, f"{name}.yaml"))
        reach = read_reachability(world)
        assert reach is not None
        bounds.append(G.world_bound_s(world, reach))
    assert 0 < bounds[0] < bounds[1]
    assert G.budget_s(bounds[1]) == math.ceil(4 * bounds[1]) > 300.0
    # the wall-time line says how loaded the machine was
    note = G._load_note({"load_average": {"start": 15.1, "end": 14.2}, "cpu_count": 2})
    assert (
        note
        == "; load average 15.1 at the start, 14.2 at the end on 2 cores (other work shared the machine)"
    )
    assert G._load_note({"load_average": {"start": None, "end": None}}) == ""


@pytest.mark.slow
def test_a_mission_on_a_cramped_generated_world(tmp_path: Path) -> None:
    """A viaduct_2-sized world at the narrowest spacing (footprint + two stand-offs + <= 0.3 m):
    the real stack for 20 s of robot time at 320x240 never touches anything, maps a column,
    and the benchmark scores the run against the reachable faces."""
    from executive.config import build
    from executive.mission.runner import run_mission

    data = generate_world(
        1, columns=(2, 2), layouts=("two_rows",), cramped_p=1.0, walls=(0, 0), clutter=(1, 1),
        section_m=(0.5, 0.8), skew_deg=(0.0, 10.0),
    )  # fmt: skip
    path = _write(tmp_path, data, "cramped.yaml")
    world = load_world(path)
    reach = read_reachability(world)
    assert reach is not None
    gap = polygon_gap(*(column_footprint(c) for c in world.columns))
    assert gap <= 2 * RADIUS[world.robot.model] + 2 * reach.standoff_m + 0.3 + 1e-6
    options = {"segmenter": "oracle", "max_sim_time_s": 20.0, "width": 320, "height": 240}
    cfg = build(
        {
            "world": str(path),
            "out": tmp_path / "run",
            "progress": False,
            "standoff_m": reach.standoff_m,
            **options,
        }
    )
    s = run_mission(cfg, stream=io.StringIO())
    assert s.outcome in ("completed", "timeout") and s.collisions == 0
    assert s.columns_mapped >= 1
    scored = G.score_world("gen:1", path, [tmp_path / "run"])
    assert scored["finished"] == 1 and scored["reachable_faces"] == len(reach.reachable)
    run = scored["runs"][0]
    assert run["collisions"] == 0 and run["kinematic_bound_s"] > 0
    assert 0 <= run["within_125mm"] <= run["within_250mm"] <= len(reach.reachable)


def test_cramped_round_worlds_label_their_quadrants_honestly(tmp_path: Path) -> None:
    """viaduct_2-sized worlds of round piers at the narrowest spacing: the circles keep the
    gap the robot needs, each quadrant goal stands off from the curved surface, and a goal
    labelled reachable keeps the robot's footprint clear of every body."""
    from sim.geometry import point_polygon_distance
    from sim.world import clutter_footprint, true_face_goals

    for seed in range(4):
        data = generate_world(seed, columns=(2, 3), cramped_p=1.0, round_p=1.0)
        world = load_world(_write(tmp_path, data, f"round-{seed}.yaml"))
        reach = read_reachability(world)
        assert reach is not None and all(c.round for c in world.columns)
        r_robot, s = RADIUS[world.robot.model], reach.standoff_m
        cols = world.columns
        for i in range(len(cols)):
            for j in range(i):
                gap = math.hypot(cols[i].x - cols[j].x, cols[i].y - cols[j].y)
                assert gap - cols[i].radius - cols[j].radius >= 2 * r_robot + 2 * s - 0.01
        labels = {(f.column_index, f.face): f for f in reach.faces}
        for g in true_face_goals(world, s):
            col = cols[g.column_index]
            assert math.hypot(g.x - col.x, g.y - col.y) == pytest.approx(col.radius + s)
            if not labels[(g.column_index, g.face)].reachable:
                continue
            p = np.array([[g.x, g.y]])
            for c in cols:
                assert math.hypot(g.x - c.x, g.y - c.y) - c.radius >= r_robot - 1e-6
            for cl in world.clutter:
                assert point_polygon_distance(p, clutter_footprint(cl))[0] >= r_robot - 1e-6
