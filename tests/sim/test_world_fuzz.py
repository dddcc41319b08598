"""sim.world.load_world under fuzzing: every document loads into a valid World or raises a
one-line WorldError naming the file; never another exception, never a hang."""

from __future__ import annotations

import copy
import math
import signal
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from robots.spec import TurtleBot3Spec
from sim.world import WORLDS_DIR, World, WorldError, load_world

SHIPPED = {p.stem: yaml.safe_load(p.read_text()) for p in sorted(WORLDS_DIR.glob("*.yaml"))}
FUZZ = settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


@contextmanager
def _time_limit(seconds: int) -> Iterator[None]:
    def _alarm(signum: int, frame: Any) -> None:
        raise TimeoutError(f"load_world took longer than {seconds} s")

    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _rect_local(
    p: np.ndarray, x: float, y: float, yaw: float
) -> np.ndarray:  # world points -> rect frame
    c, s = math.cos(yaw), math.sin(yaw)
    d = p - np.array([x, y])
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)


def _shapes(world: World) -> list[tuple[str, Any]]:
    """('rect', (x, y, sx, sy, yaw)) or ('circle', (x, y, r)) for every body on the floor."""
    out: list[tuple[str, Any]] = []
    for c in world.columns:
        out.append(("rect", (c.x, c.y, c.width, c.depth, c.yaw_rad)))
    for k in world.clutter:
        if k.type == "cylinder":
            out.append(("circle", (k.x, k.y, k.size[0] / 2)))
        else:
            out.append(("rect", (k.x, k.y, k.size[0], k.size[1], k.yaw_rad)))
    return out


def _samples(shape: tuple[str, Any], n: int = 15) -> np.ndarray:
    """Points spread over the interior of a shape (shrunk by 0.1 %), corners included."""
    kind, a = shape
    f = np.linspace(-0.499, 0.499, n)
    if kind == "rect":
        x, y, sx, sy, yaw = a
        u, v = np.meshgrid(f * sx, f * sy)
        c, s = math.cos(yaw), math.sin(yaw)
        return np.stack([x + c * u - s * v, y + s * u + c * v], axis=-1).reshape(-1, 2)
    x, y, r = a
    rr, tt = np.meshgrid(np.linspace(0, 0.999 * r, n), np.linspace(0, 2 * math.pi, 2 * n))
    return np.stack([x + rr * np.cos(tt), y + rr * np.sin(tt)], axis=-1).reshape(-1, 2)


def _strictly_inside(shape: tuple[str, Any], pts: np.ndarray, margin: float = 1e-4) -> bool:
    kind, a = shape
    if kind == "rect":
        x, y, sx, sy, yaw = a
        q = _rect_local(pts, x, y, yaw)
        return bool(
            ((np.abs(q[:, 0]) < sx / 2 - margin) & (np.abs(q[:, 1]) < sy / 2 - margin)).any()
        )
    x, y, r = a
    return bool((np.hypot(pts[:, 0] - x, pts[:, 1] - y) < r - margin).any())


def _distance(shape: tuple[str, Any], p: np.ndarray) -> float:
    """Distance from a point to a shape (0 inside)."""
    kind, a = shape
    if kind == "rect":
        x, y, sx, sy, yaw = a
        q = np.abs(_rect_local(p, x, y, yaw))
        return float(np.hypot(max(q[0] - sx / 2, 0.0), max(q[1] - sy / 2, 0.0)))
    x, y, r = a
    return max(float(np.hypot(p[0] - x, p[1] - y)) - r, 0.0)


def _check_world_invariants(world: World) -> None:
    """What the loader promises, checked here with independent geometry."""
    d = world.deck
    assert d.length > 0 and d.width > 0 and d.soffit >= 0.5
    for c in world.columns:
        vals = (c.x, c.y, c.width, c.depth, c.height, c.yaw_rad)
        assert all(math.isfinite(v) for v in vals), c
        assert c.width > 0 and c.depth > 0 and 0 < c.height <= d.soffit + 1e-9
        corners = _samples(("rect", (c.x, c.y, c.width, c.depth, c.yaw_rad)), 2)
        q = _rect_local(corners, d.x, d.y, d.yaw_rad)
        tol = 1e-6 * max(1.0, d.length, d.width)
        assert (np.abs(q[:, 0]) <= d.length / 2 + tol).all(), f"column {c.id} off the deck"
        assert (np.abs(q[:, 1]) <= d.width / 2 + tol).all(), f"column {c.id} off the deck"
    for k in world.clutter:
        assert all(math.isfinite(v) and v > 0 for v in k.size), k
        assert math.isfinite(k.x) and math.isfinite(k.y) and math.isfinite(k.yaw_rad)
    assert len({c.id for c in world.columns}) == len(world.columns)
    shapes = _shapes(world)
    for i in range(len(shapes)):
        for j in range(i):
            assert not _strictly_inside(shapes[j], _samples(shapes[i])), f"bodies {i}, {j} overlap"
            assert not _strictly_inside(shapes[i], _samples(shapes[j])), f"bodies {i}, {j} overlap"
    radius = TurtleBot3Spec.by_name(world.robot.model).footprint_radius_m
    robot = np.array([world.robot.x, world.robot.y])
    assert np.isfinite(robot).all()
    for s in shapes:
        assert _distance(s, robot) >= radius - 1e-6, "robot start inside a body"
    assert 16 <= world.camera.width <= 4096 and 16 <= world.camera.height <= 4096
    assert math.isfinite(world.camera.rate_hz) and world.camera.rate_hz > 0


def _load(tmp_path: Path, data: bytes | str, name: str = "fuzz.yaml") -> World | None:
    """load_world on ``data`` written to a file: a World, or None after a proper WorldError."""
    path = tmp_path / name
    if isinstance(data, str):
        path.write_text(data, encoding="utf-8")
    else:
        path.write_bytes(data)
    try:
        with _time_limit(10):
            world = load_world(path)
    except WorldError as exc:
        msg = str(exc)
        assert isinstance(exc, ValueError)
        assert "\n" not in msg and "\r" not in msg, f"multi-line message: {msg!r}"
        assert msg.startswith(str(path)), f"message does not name the file: {msg!r}"
        assert len(msg) < 2000, "message too long for one line"
        return None
    assert isinstance(world, World)
    _check_world_invariants(world)
    return world


# ---------------------------------------------------------------------------------------------
# strategies

_SCALARS = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.integers(min_value=10**300, max_value=10**400),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, -0.0, 1e308, -1e308, 1e-308, float("nan"), float("inf")]),
    st.text(max_size=12),
    st.sampled_from(["burger", "waffle_pi", "box", "cylinder", "nonbridge", "C1", "", "\n"]),
)
_VALUES = st.recursive(
    _SCALARS,
    lambda kids: st.one_of(
        st.lists(kids, max_size=4), st.dictionaries(st.text(max_size=8), kids, max_size=4)
    ),
    max_leaves=12,
)
_KEYS = st.sampled_from(
    [
        "name",
        "seed",
        "bridge",
        "deck",
        "columns",
        "beams",
        "clutter",
        "robot",
        "camera",
        "x",
        "y",
        "width",
        "depth",
        "length",
        "soffit",
        "size",
        "radius",
        "height",
        "type",
        "label",
        "model",
        "yaw_deg",
        "faults",
        "id",
        "rails",
        "bogus",
    ]
)


def _paths(doc: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every key path into a nested document (dict keys and list indices)."""
    out: list[tuple[Any, ...]] = []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out.append(prefix + (k,))
            out.extend(_paths(v, prefix + (k,)))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out.append(prefix + (i,))
            out.extend(_paths(v, prefix + (i,)))
    return out


@st.composite
def mutated_world(draw: st.DrawFn) -> str:
    """A shipped world with a few keys deleted, renamed or given odd values, dumped as YAML."""
    doc = copy.deepcopy(SHIPPED[draw(st.sampled_from(sorted(SHIPPED)))])
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(doc)
        path = draw(st.sampled_from(paths))
        parent = doc
        for k in path[:-1]:
            parent = parent[k]
        key = path[-1]
        op = draw(st.sampled_from(["delete", "rename", "value", "scale"]))
        if op == "delete":
            del parent[key]
        elif op == "rename" and isinstance(parent, dict):
            new = draw(_KEYS | st.text(max_size=6))
            parent[new] = parent.pop(key)
        elif (
            op == "scale"
            and isinstance(parent[key], (int, float))
            and not isinstance(parent[key], bool)
            and abs(parent[key]) < 1e12
        ):
            f = draw(st.sampled_from([-1.0, 0.0, 1e-9, 0.5, 2.0, 10.0, 1e6, 1e300]))
            parent[key] = parent[key] * f
        else:
            parent[key] = draw(_VALUES)
    return yaml.safe_dump(doc, allow_unicode=draw(st.booleans()), sort_keys=False)


_TAG_SNIPPETS = [
    "!!int abc",
    "!!float null",
    "!!float abc",
    "!!int 1.5",
    "!!bool maybe",
    "!!str 3",
    "!foo 1",
    "!!binary notbase64@@",
    "!!timestamp 2001-12-14",
    "*undefined_alias",
    "&a [*a]",
    "{a: 1, a: 2}",
    "[" * 60 + "]" * 60,
    "{x: " * 60 + "1" + "}" * 60,
    "1" * 400,
    "-" + "9" * 400,
    "9" * 400 + ".0",
    ".nan",
    "-.inf",
    "0x1F",
    "0o17",
    "1:30",
    "1_000",
    '"\\x00"',
    "'\n'",
    "? [a, b]\n  : 1",
]


@st.composite
def tagged_world(draw: st.DrawFn) -> str:
    """A shipped world's text with one scalar replaced by an odd YAML snippet."""
    text = (WORLDS_DIR / f"{draw(st.sampled_from(sorted(SHIPPED)))}.yaml").read_text()
    snippet = draw(st.sampled_from(_TAG_SNIPPETS))
    key = draw(
        st.sampled_from(
            [
                "x: ",
                "width: ",
                "soffit: ",
                "seed: ",
                "name: ",
                "model: ",
                "rails: ",
                "id: ",
                "yaw_deg: ",
                "rate_hz: ",
            ]
        )
    )
    pos = text.find(key)
    assume(pos >= 0)
    start = pos + len(key)
    end = start
    while end < len(text) and text[end] not in ",}\n":
        end += 1
    flow = text.rfind("{", 0, start) > text.rfind("\n", 0, start)
    if flow or "\n" in snippet or snippet.startswith(("[", "{", "?")):
        snippet = snippet.replace("\n", " ") if flow else snippet
    return text[:start] + snippet + text[end:]


# ---------------------------------------------------------------------------------------------
# tests


@FUZZ
@given(doc=_VALUES)
def test_random_documents_load_or_raise_world_error(tmp_path: Path, doc: Any) -> None:
    _load(tmp_path, yaml.safe_dump(doc))


@FUZZ
@given(doc=st.dictionaries(_KEYS, _VALUES, max_size=6))
def test_random_mappings_with_world_keys(tmp_path: Path, doc: dict[str, Any]) -> None:
    _load(tmp_path, yaml.safe_dump(doc))


@FUZZ
@given(text=mutated_world())
def test_mutated_shipped_worlds(tmp_path: Path, text: str) -> None:
    _load(tmp_path, text)


@FUZZ
@given(text=tagged_world())
def test_odd_yaml_scalars_in_shipped_worlds(tmp_path: Path, text: str) -> None:
    _load(tmp_path, text)


@FUZZ
@given(
    name=st.sampled_from(sorted(SHIPPED)),
    cut=st.floats(0.0, 1.0),
    junk=st.binary(max_size=8),
    where=st.floats(0.0, 1.0),
)
def test_truncated_and_corrupted_bytes(
    tmp_path: Path, name: str, cut: float, junk: bytes, where: float
) -> None:
    raw = (WORLDS_DIR / f"{name}.yaml").read_bytes()
    raw = raw[: int(len(raw) * cut)]
    at = int(len(raw) * where)
    _load(tmp_path, raw[:at] + junk + raw[at:])


@pytest.mark.parametrize(
    "data",
    [
        b"\xff\xfe\x00bridge",
        b"name: caf\xe9\n",
        b"\x00\x01\x02",
        b"name: a\x07b\n",
        b"",
        b"   \n# only a comment\n",
        b"---\n...\n---\nname: a\n",
        b"bridge: !!python/object:os.system {}\n",
    ],
)
def test_bad_bytes_raise_a_one_line_world_error(tmp_path: Path, data: bytes) -> None:
    assert _load(tmp_path, data) is None


def test_deeply_nested_document_is_a_world_error(tmp_path: Path) -> None:
    assert _load(tmp_path, "bridge: " + "[" * 20000 + "]" * 20000 + "\n") is None
    assert _load(tmp_path, "faults: " + "{a: " * 20000 + "1" + "}" * 20000 + "\n") is None


def test_huge_integer_for_a_number_is_a_world_error(tmp_path: Path) -> None:
    text = (
        (WORLDS_DIR / "viaduct_2.yaml").read_text().replace("soffit: 4.0", "soffit: " + "9" * 400)
    )
    assert _load(tmp_path, text) is None
    text = (
        (WORLDS_DIR / "viaduct_2.yaml").read_text().replace("rate_hz: 30", "rate_hz: !!float null")
    )
    assert _load(tmp_path, text) is None


def test_non_finite_clutter_size_is_a_world_error(tmp_path: Path) -> None:
    text = (WORLDS_DIR / "cluttered_6.yaml").read_text()
    for bad in (".nan", ".inf", "1" * 400):
        bad_text = text.replace("size: [0.6, 0.6, 0.5]", f"size: [{bad}, 0.6, 0.5]")
        assert bad_text != text
        assert _load(tmp_path, bad_text) is None


@st.composite
def random_world(draw: st.DrawFn) -> dict[str, Any]:
    """Plausible worlds with random geometry: often valid, sometimes overlapping."""
    length = draw(st.floats(2.0, 30.0))
    width = draw(st.floats(2.0, 12.0))
    deck = {
        "x": draw(st.floats(-10, 10)),
        "y": draw(st.floats(-10, 10)),
        "length": length,
        "width": width,
        "soffit": draw(st.floats(0.5, 8.0)),
        "yaw_deg": draw(st.floats(-180, 180)),
    }
    span = max(length, width)
    n = draw(st.integers(1, 6))
    columns = [
        {
            "x": deck["x"] + draw(st.floats(-span / 2, span / 2)),
            "y": deck["y"] + draw(st.floats(-span / 2, span / 2)),
            "width": draw(st.floats(0.1, 2.0)),
            "depth": draw(st.floats(0.1, 2.0)),
            "yaw_deg": draw(st.floats(-90, 90)),
        }
        for _ in range(n)
    ]
    clutter = []
    for _ in range(draw(st.integers(0, 4))):
        item: dict[str, Any] = {
            "x": deck["x"] + draw(st.floats(-span, span)),
            "y": deck["y"] + draw(st.floats(-span, span)),
        }
        if draw(st.booleans()):
            item.update(type="box", size=[draw(st.floats(0.05, 2.0)) for _ in range(3)])
            item["yaw_deg"] = draw(st.floats(-180, 180))
        else:
            item.update(type="cylinder", radius=draw(st.floats(0.02, 1.0)), height=1.0)
        clutter.append(item)
    robot = {
        "model": draw(st.sampled_from(["burger", "waffle_pi"])),
        "x": deck["x"] + draw(st.floats(-span, span)),
        "y": deck["y"] + draw(st.floats(-span, span)),
    }
    return {"bridge": {"deck": deck, "columns": columns}, "clutter": clutter, "robot": robot}


@settings(max_examples=200, deadline=None, suppress_health_check=list(HealthCheck))
@given(doc=random_world())
def test_random_worlds_that_load_keep_the_invariants(tmp_path: Path, doc: dict[str, Any]) -> None:
    world = _load(tmp_path, yaml.safe_dump(doc))
    if world is not None:
        assert len(world.columns) == len(doc["bridge"]["columns"])
        assert len(world.clutter) == len(doc["clutter"])


def test_a_valid_random_world_is_accepted(tmp_path: Path) -> None:
    doc = {
        "bridge": {
            "deck": {"x": 0, "y": 0, "length": 10, "width": 6, "soffit": 3},
            "columns": [
                {"x": -3, "y": 0, "width": 1, "depth": 1},
                {"x": 3, "y": 0, "width": 1, "depth": 1},
            ],
        },
        "clutter": [{"type": "cylinder", "x": 0, "y": 2, "radius": 0.2, "height": 1}],
        "robot": {"x": 0, "y": 0},
    }
    world = _load(tmp_path, yaml.safe_dump(doc))
    assert world is not None and [c.id for c in world.columns] == ["C1", "C2"]


_BASE = (WORLDS_DIR / "viaduct_2.yaml").read_text()


@pytest.mark.parametrize(
    ("old", "new", "reason"),
    [
        ("seed: 0", "seed: -3", "seed: must be >= 0"),
        ("rails: true", "rails: true\nfaults: {? [a, b] : 1}", "faults: cannot read"),
        ("rails: true", 'rails: true\n  "a\\nb": 1', "a\\nb: unknown key"),
        ("length: 12.0", "length: 1.0e+300", "bridge.deck.length: number 1.0e+300 is too large"),
        ("soffit: 4.0", "soffit: " + "9" * 400, "bridge.deck.soffit: number 99999"),
        ("rate_hz: 30", "rate_hz: !!float null", "camera.rate_hz: cannot read 'null' as float"),
        ("x: -1.5", "x: !!int abc", "robot.x: cannot read 'abc' as int"),
        ("rails: true", "rails: !!bool maybe", "bridge.rails: cannot read 'maybe' as bool"),
    ],
)
def test_fuzz_findings_are_one_line_world_errors(
    tmp_path: Path, old: str, new: str, reason: str
) -> None:
    path = tmp_path / "w.yaml"
    path.write_text(_BASE.replace(old, new, 1))
    with pytest.raises(WorldError) as info:
        load_world(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}:") and "\n" not in msg
    assert reason in msg, msg
