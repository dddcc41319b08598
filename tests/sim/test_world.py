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
