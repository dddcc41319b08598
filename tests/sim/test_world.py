"""World files: loading, validation errors (file, line, key), geometry checks, face goals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.world import (
    WORLDS_DIR,
    WorldError,
    column_faces,
    load_world,
    parse_world,
    true_face_goals,
)

BASE = """\
name: t
seed: 3
bridge:
  deck: {x: 0.0, y: 0.0, length: 10.0, width: 6.0, soffit: 4.0}
  columns:
    - {id: A, x: 2.0, y: 1.0, width: 1.0, depth: 0.6, yaw_deg: 90}
robot: {model: burger, x: -2.0, y: 0.0, yaw_deg: 0}
"""


def test_shipped_worlds_load() -> None:
    names = sorted(p.stem for p in WORLDS_DIR.glob("*.yaml"))
    for required in (
        "viaduct_2",
        "viaduct_6",
        "viaduct_12",
        "lowtexture_6",
        "skewed_6",
        "cluttered_6",
    ):
        assert required in names
    for name in names:
        w = load_world(name)
        assert w.path is not None and w.path.name == f"{name}.yaml"
    assert len(load_world("viaduct_6").columns) == 6
    assert len(load_world("viaduct_12").columns) == 12
    assert load_world("lowtexture_6").low_texture and not load_world("viaduct_6").low_texture
    assert len(load_world("cluttered_6").clutter) > 0


def test_defaults_and_units() -> None:
    w = parse_world(BASE, "t.yaml")
    c = w.columns[0]
    assert c.height == 4.0  # defaults to the soffit
    assert c.yaw_rad == pytest.approx(math.pi / 2)
    assert w.camera.width == 640 and w.camera.hfov_rad == pytest.approx(math.radians(60))
    assert w.deck.thickness == 0.8
    assert w.faults == {}


def test_faults_kept_raw() -> None:
    w = parse_world(BASE + "faults:\n  odom_slip: {at_s: 3.0, value: 0.2}\n", "t.yaml")
    assert w.faults == {"odom_slip": {"at_s": 3.0, "value": 0.2}}
    with pytest.raises(WorldError, match=r"t.yaml:8: faults: expected a mapping"):
        parse_world(BASE + "faults: [1, 2]\n", "t.yaml")


def _alias_bomb(levels: int) -> str:
    """A ``faults:`` entry whose value is 9**levels leaves of aliased lists (a "billion laughs")."""
    lines = ["faults:", "  drop:", "    - &a0 [x, x, x, x, x, x, x, x, x]"]
    for i in range(1, levels):
        lines.append(f"    - &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]")
    return "\n".join(lines) + "\n"


@pytest.mark.timeout(20)
def test_an_alias_bomb_in_faults_is_refused_before_it_is_expanded() -> None:
    # nine levels: a MemoryError when the faults' error message quoted the value; eight: 351 MB
    with pytest.raises(WorldError) as exc:
        parse_world(BASE + _alias_bomb(9), "bomb.yaml")
    msg = str(exc.value)
    assert msg == (
        "bomb.yaml:10: <yaml>: anchors and aliases are not allowed in world files (&a0); "
        "write the value out"
    )


def test_anchors_and_aliases_anywhere_in_a_world_file_are_one_line_errors() -> None:
    text = BASE.replace("{x: 0.0, y: 0.0, length", "&deck {x: 0.0, y: 0.0, length")
    with pytest.raises(WorldError, match=r"^t.yaml:4: <yaml>: anchors and aliases .*\(&deck\)"):
        parse_world(text, "t.yaml")
    text = BASE.replace("x: -2.0", "x: *nowhere")
    with pytest.raises(WorldError, match=r"^t.yaml:7: <yaml>: anchors and aliases .*\(\*nowhere\)"):
        parse_world(text, "t.yaml")
    long_name = "a" * 5000
    with pytest.raises(WorldError) as exc:
        parse_world(BASE.replace("seed: 3", f"seed: &{long_name} 3"), "t.yaml")
    assert len(str(exc.value)) < 200 and "\n" not in str(exc.value)


def test_unknown_key_names_file_line_and_key() -> None:
    text = BASE.replace("width: 1.0, depth", "widht: 1.0, depth")
    with pytest.raises(WorldError) as exc:
        parse_world(text, "bad.yaml")
    msg = str(exc.value)
    assert msg.startswith("bad.yaml:6: bridge.columns[0].widht: unknown key")
    with pytest.raises(WorldError, match=r"bad.yaml:8: colour: unknown key"):
        parse_world(BASE + "colour: red\n", "bad.yaml")


def test_wrong_type_and_missing_key() -> None:
    with pytest.raises(
        WorldError, match=r"x.yaml:4: bridge.deck.length: expected a number, got a string 'long'"
    ):
        parse_world(BASE.replace("length: 10.0", "length: long"), "x.yaml")
    with pytest.raises(WorldError, match=r"x.yaml:4: bridge.deck.soffit: required key is missing"):
        parse_world(BASE.replace(", soffit: 4.0", ""), "x.yaml")
    with pytest.raises(WorldError, match=r"x.yaml:\d+: low_texture: expected true or false"):
        parse_world(BASE + "low_texture: 3\n", "x.yaml")
    with pytest.raises(WorldError, match=r"bridge.deck.width: must be > 0"):
        parse_world(BASE.replace("width: 6.0", "width: -6.0"), "x.yaml")
    with pytest.raises(WorldError, match=r"x.yaml:\d+: <yaml>: not valid YAML"):
        parse_world(BASE + "robot: {x: [\n", "x.yaml")


def test_robot_inside_column_rejected() -> None:
    text = BASE.replace("x: -2.0, y: 0.0, yaw", "x: 2.1, y: 1.0, yaw")
    with pytest.raises(
        WorldError, match=r"r.yaml:7: robot: robot start \(2.1, 1.0\).*inside or touching column A"
    ):
        parse_world(text, "r.yaml")


def test_overlap_and_outside_deck_rejected() -> None:
    two = BASE.replace("robot:", "    - {id: B, x: 2.5, y: 1.2, width: 1.0, depth: 1.0}\nrobot:")
    with pytest.raises(
        WorldError, match=r"o.yaml:7: bridge.columns\[1\]: column B overlaps column A"
    ):
        parse_world(two, "o.yaml")
    out = BASE.replace(
        "x: 2.0, y: 1.0", "x: 2.0, y: 2.9"
    )  # half-depth 0.5 after yaw 90 -> y 3.4 > 3
    with pytest.raises(WorldError, match=r"column A at \(2.0, 2.9\) is not under the deck"):
        parse_world(out, "o.yaml")
    clutter = BASE + "clutter:\n  - {type: cylinder, x: 2.0, y: 1.7, radius: 0.3, height: 1.0}\n"
    with pytest.raises(WorldError, match=r"clutter\[0\] \(cylinder\) overlaps column A"):
        parse_world(clutter, "o.yaml")
    tall = BASE.replace("yaw_deg: 90}", "yaw_deg: 90, height: 5.0}")
    with pytest.raises(WorldError, match=r"height: column height 5.0 m is above the deck soffit"):
        parse_world(tall, "o.yaml")


def test_unknown_world_name() -> None:
    with pytest.raises(
        FileNotFoundError, match=r"nosuchworld: world file not found \(shipped worlds: .*viaduct_6"
    ):
        load_world("nosuchworld")


def test_column_faces_and_true_goals_hand_computed() -> None:
    w = parse_world(BASE, "t.yaml")
    col = w.columns[0]  # at (2, 1), width 1.0 along its x (= world +y after yaw 90), depth 0.6
    faces = column_faces(col)
    (f0, c0, n0), (f1, c1, n1), (f2, c2, n2), (f3, c3, n3) = faces
    np.testing.assert_allclose(n0, [0, 1], atol=1e-12)
    np.testing.assert_allclose(c0, [2.0, 1.5], atol=1e-12)
    np.testing.assert_allclose(n1, [-1, 0], atol=1e-12)
    np.testing.assert_allclose(c1, [1.7, 1.0], atol=1e-12)
    np.testing.assert_allclose(c2, [2.0, 0.5], atol=1e-12)
    np.testing.assert_allclose(c3, [2.3, 1.0], atol=1e-12)
    goals = true_face_goals(w, 1.0)
    assert [g.face for g in goals] == [0, 1, 2, 3]
    g0, g1 = goals[0], goals[1]
    assert (g0.x, g0.y) == pytest.approx((2.0, 2.5))
    assert g0.yaw == pytest.approx(-math.pi / 2)  # looking back at the face, towards -y
    assert (g1.x, g1.y) == pytest.approx((0.7, 1.0))
    assert g1.yaw == pytest.approx(0.0, abs=1e-12)
    assert g0.column_id == "A" and g0.column_index == 0


ROUND = """\
name: r
bridge:
  deck: {x: 0.0, y: 0.0, length: 10.0, width: 6.0, soffit: 3.0}
  columns:
    - {id: R, x: 2.0, y: 1.0, shape: round, diameter: 0.6%s}
    - {id: B, x: -2.0, y: 1.0, width: 0.6, depth: 0.6}
robot: {model: burger, x: -2.0, y: -2.0, yaw_deg: 30}
"""


def test_a_round_column_parses_with_its_quadrant_faces_from_the_surface() -> None:
    w = parse_world(ROUND % "", "r.yaml")
    col, box = w.columns
    assert col.round and col.shape == "round" and not box.round and box.shape == "box"
    assert (col.width, col.depth, col.radius) == (0.6, 0.6, 0.3)
    # no yaw_deg: the quadrants follow the robot's start heading (the mission's map axes)
    assert col.yaw_rad == pytest.approx(math.radians(30))
    assert parse_world(ROUND % ", yaw_deg: -10", "r.yaml").columns[0].yaw_rad == pytest.approx(
        math.radians(-10)
    )
    for face, centre, n in column_faces(col):
        a = math.radians(30 + 90 * face)
        np.testing.assert_allclose(n, [math.cos(a), math.sin(a)], atol=1e-12)
        np.testing.assert_allclose(centre, [2 + 0.3 * n[0], 1 + 0.3 * n[1]], atol=1e-12)
    for g in true_face_goals(w, 0.8)[:4]:  # 0.3 + 0.8 from the centre, facing it
        assert math.hypot(g.x - 2.0, g.y - 1.0) == pytest.approx(1.1)
        assert math.atan2(1.0 - g.y, 2.0 - g.x) == pytest.approx(g.yaw)


def test_round_column_errors_name_the_key() -> None:
    with pytest.raises(WorldError, match=r"r.yaml:5: bridge.columns\[0\].width: a round column "
                                         "takes diameter"):  # fmt: skip
        parse_world(ROUND % ", width: 0.6", "r.yaml")
    with pytest.raises(WorldError, match=r"columns\[0\].diameter: required key is missing"):
        parse_world(ROUND.replace("diameter: 0.6%s", "yaw_deg: 0"), "r.yaml")
    with pytest.raises(WorldError, match="unknown column shape 'oval'"):
        parse_world(ROUND.replace("shape: round", "shape: oval") % "", "r.yaml")
    with pytest.raises(WorldError, match="a box column takes width and depth, not diameter"):
        parse_world(ROUND.replace("width: 0.6, depth: 0.6", "diameter: 0.6") % "", "r.yaml")
    # the circle, not its bounding square, is what overlaps: (2.5, 1.5) is 0.1 m clear of it
    near = ROUND.replace(
        "    - {id: B", "    - {id: N, x: 2.52, y: 1.52, width: 0.2, depth: 0.2}\n    - {id: B"
    )
    parse_world(near % "", "r.yaml")
    with pytest.raises(WorldError, match="overlaps column R"):
        parse_world(near.replace("x: 2.52, y: 1.52", "x: 2.35, y: 1.0") % "", "r.yaml")


def test_a_round_column_is_a_textured_cylinder_that_collides_as_one() -> None:
    from core.camera import CameraIntrinsics
    from robots.port import Pose2D
    from robots.spec import CameraMount
    from sim.render import RaycastRenderer
    from sim.scene import build_scene
    from sim.textures import build_atlas

    w = parse_world(ROUND % "", "r.yaml")
    mesh = build_scene(w)
    prims = [p for p in mesh.primitives if p.label == 4]
    assert prims[0].kind == "cylinder" and prims[0].size == (0.6, 0.6, 3.0)
    assert prims[0].center == (2.0, 1.0, 1.5) and prims[1].kind == "box"
    # every vertex of the column's side lies on its circle (to the 3 mm chord sag)
    v = mesh.vertices[np.unique(mesh.triangles[mesh.labels == 4])].astype(float)
    r = np.hypot(v[:, 0] - 2.0, v[:, 1] - 1.0)
    side = (r > 0.2) & (r < 0.4)
    np.testing.assert_allclose(r[side], 0.3, atol=1e-5)
    K = CameraIntrinsics.from_hfov(128, 96, math.radians(60))
    ren = RaycastRenderer(mesh, build_atlas(w.seed), K, threads=1)
    try:  # looking at the column from 1.2 m in front of its surface, along -x
        T = Pose2D(2.0 + 0.3 + 1.2, 1.0, math.pi).T() @ CameraMount(x_m=0.0).T_base_cam()
        rgb, depth, labels = ren.render(T)
        row = labels[48]
        assert row[64] == 4 and depth[48, 64] == pytest.approx(1.2, abs=0.005)
        cols = np.flatnonzero(row == 4)  # the silhouette of a 0.3 m circle seen from 1.5 m
        half = math.asin(0.3 / 1.5)
        assert cols.max() - cols.min() + 1 == pytest.approx(2 * K.fx * math.tan(half), abs=2)
        d = depth[48, cols]  # the surface curves away from the middle
        assert d[0] > d[len(d) // 2] + 0.05 and d[-1] > d[len(d) // 2] + 0.05
        assert rgb[labels == 4].std() > 5  # textured
    finally:
        ren.close()


def test_reachability_of_a_round_column_uses_its_circle() -> None:
    from sim.reachability import face_reachability

    w = parse_world(ROUND % ", yaw_deg: 45", "r.yaml")
    reach = face_reachability(w, 0.5)
    assert all(f.reachable for f in reach)
    # a wall 0.65 m from the circle's +x point: face 0's goal (stand-off 0.5 m, radius 0.1 m) is
    # blocked, but the wall is 0.2 m clear of what would be the +x face of the bounding square
    wall = "clutter:\n  - {type: box, x: 3.05, y: 1.0, size: [0.2, 4.0, 1.0], label: nonbridge}\n"
    w = parse_world((ROUND % ", yaw_deg: 0").replace("robot:", wall + "robot:"), "r.yaml")
    reach = face_reachability(w, 0.5)
    assert [f.reachable for f in reach[:4]] == [False, True, True, True]
    assert reach[0].why == "goal_in_collision"
