"""World files (``sim/worlds/*.yaml``): loading, validation and ground-truth face goals.

A world file is validated into frozen dataclasses. Every error is one line of the form
``file:line: key.path: reason``; impossible worlds (overlapping bodies, a robot inside a column,
columns outside the deck) are rejected with the reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from core.labels import LABEL_NAMES, Label
from sim.geometry import circle_polygon, point_in_polygon, polygons_overlap, rect_corners
from sim.yaml_nodes import AliasRefused, NoAliasLoader, WorldError, _Ctx, _kind, _Map

__all__ = [
    "WORLDS_DIR",
    "WorldError",
    "World",
    "Deck",
    "Beam",
    "Column",
    "Clutter",
    "RobotStart",
    "CameraConfig",
    "TrueGoal",
    "load_world",
    "parse_world",
    "resolve_world_path",
    "column_faces",
    "true_face_goals",
    "column_footprint",
    "clutter_footprint",
    "deck_footprint",
    "rect_corners",
    "circle_polygon",
    "polygons_overlap",
    "point_in_polygon",
]

WORLDS_DIR = Path(__file__).resolve().parent / "worlds"
"""Where the shipped worlds live; ``load_world("viaduct_6")`` resolves here."""


# ---------------------------------------------------------------------------------------------
# dataclasses


@dataclass(frozen=True)
class Deck:
    """Deck slab: a box whose underside (soffit) is ``soffit`` metres above the floor."""

    x: float
    y: float
    length: float
    """Extent along the deck's own x axis (after ``yaw_rad``)."""
    width: float
    thickness: float
    soffit: float
    yaw_rad: float


@dataclass(frozen=True)
class Beam:
    """A beam hanging under the deck: from ``soffit - depth`` up to the soffit."""

    x: float
    y: float
    length: float
    width: float
    depth: float
    yaw_rad: float


@dataclass(frozen=True)
class Column:
    """A column standing on the floor: rectangular (``width`` along its own x, ``depth`` along
    y) or round (``shape == "round"``: a cylinder whose diameter is ``width == depth``; its four
    faces are the quadrant views whose normals point along ``yaw_rad + k * 90 deg``)."""

    id: str
    x: float
    y: float
    width: float
    depth: float
    yaw_rad: float
    height: float
    shape: str = "box"
    """``box`` (rectangular section) or ``round`` (circular section)."""

    @property
    def round(self) -> bool:
        return self.shape == "round"

    @property
    def radius(self) -> float:
        """Half the diameter of a round column (m); half the width of a rectangular one."""
        return self.width / 2.0


@dataclass(frozen=True)
class Clutter:
    """A box or an upright cylinder on the floor, labelled with a Tokaido class."""

    type: str
    """``box`` or ``cylinder``."""
    x: float
    y: float
    size: tuple[float, float, float]
    """Box extents (x, y, z); for a cylinder (2r, 2r, height)."""
    yaw_rad: float
    label: int
    """Tokaido id."""


@dataclass(frozen=True)
class RobotStart:
    model: str
    x: float
    y: float
    yaw_rad: float


@dataclass(frozen=True)
class CameraConfig:
    width: int = 640
    height: int = 480
    hfov_rad: float = math.radians(60.0)
    rate_hz: float = 30.0


@dataclass(frozen=True)
class World:
    name: str
    seed: int
    deck: Deck
    beams: tuple[Beam, ...]
    columns: tuple[Column, ...]
    rails: bool
    clutter: tuple[Clutter, ...]
    robot: RobotStart
    camera: CameraConfig
    low_texture: bool = False
    """Columns get a nearly uniform concrete texture (the paper's hard case)."""
    path: Path | None = None
    """The file this world was loaded from."""
    faults: dict[str, Any] = field(default_factory=dict)
    """Raw ``faults:`` mapping, interpreted by ``sim.faults``."""
    reachability: dict[str, Any] = field(default_factory=dict)
    """Raw ``reachability:`` mapping (per true face, whether a collision-free goal exists),
    written and interpreted by ``sim.generate``."""


@dataclass(frozen=True)
class TrueGoal:
    """Ground-truth imaging goal of one column face (world frame)."""

    column_index: int
    column_id: str
    face: int
    x: float
    y: float
    yaw: float


# ---------------------------------------------------------------------------------------------
# geometry helpers


def column_footprint(col: Column) -> np.ndarray:
    """(N, 2) footprint polygon: the rectangle, or for a round column a polygon circumscribing
    its circle (conservative for overlap checks)."""
    if col.round:
        return circle_polygon(col.x, col.y, col.radius, n=48)
    return rect_corners(col.x, col.y, col.width, col.depth, col.yaw_rad)


def clutter_footprint(cl: Clutter) -> np.ndarray:
    if cl.type == "cylinder":
        return circle_polygon(cl.x, cl.y, cl.size[0] / 2)
    return rect_corners(cl.x, cl.y, cl.size[0], cl.size[1], cl.yaw_rad)


def deck_footprint(deck: Deck) -> np.ndarray:
    return rect_corners(deck.x, deck.y, deck.length, deck.width, deck.yaw_rad)


def column_faces(column: Column) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """``(face, center_xy (2,), normal_xy (2,))`` for faces 0:+x 1:+y 2:-x 3:-y of the column.

    For a round column the "face centre" is the point of the curved surface where the quadrant
    normal leaves it (centre + normal x radius), so a stand-off is measured from the surface."""
    c, s = math.cos(column.yaw_rad), math.sin(column.yaw_rad)
    ax, ay = np.array([c, s]), np.array([-s, c])
    center = np.array([column.x, column.y])
    half = (column.width / 2, column.depth / 2)
    normals = (ax, ay, -ax, -ay)
    out = []
    for face, n in enumerate(normals):
        out.append((face, center + n * half[face % 2], n.copy()))
    return out


def true_face_goals(world: World, standoff_m: float) -> list[TrueGoal]:
    """Face centre on the floor pushed out along the normal by ``standoff_m``, facing the face."""
    goals = []
    for i, col in enumerate(world.columns):
        for face, center, n in column_faces(col):
            g = center + n * standoff_m
            yaw = math.atan2(-n[1], -n[0])
            goals.append(TrueGoal(i, col.id, face, float(g[0]), float(g[1]), yaw))
    return goals


# ---------------------------------------------------------------------------------------------
# parsing with line numbers

_TOP = (
    "name",
    "seed",
    "bridge",
    "clutter",
    "robot",
    "camera",
    "low_texture",
    "faults",
    "reachability",
)
_BRIDGE = ("deck", "beams", "columns", "rails")
_DECK = ("x", "y", "length", "width", "thickness", "soffit", "yaw_deg")
_BEAM = ("x", "y", "length", "width", "depth", "yaw_deg")
_COLUMN = ("id", "x", "y", "width", "depth", "yaw_deg", "height", "shape", "diameter")
_CLUTTER = ("type", "x", "y", "size", "radius", "height", "yaw_deg", "label")
_ROBOT = ("model", "x", "y", "yaw_deg")
_CAMERA = ("width", "height", "hfov_deg", "rate_hz")


def resolve_world_path(path_or_name: str | Path) -> Path:
    """A file path, or a shipped world's name (``viaduct_6`` -> ``sim/worlds/viaduct_6.yaml``)."""
    p = Path(path_or_name)
    if p.is_file():
        return p
    shipped = WORLDS_DIR / f"{p.name}.yaml" if p.suffix == "" else WORLDS_DIR / p.name
    if len(p.parts) == 1 and shipped.is_file():
        return shipped
    known = ", ".join(sorted(q.stem for q in WORLDS_DIR.glob("*.yaml")))
    raise FileNotFoundError(f"{path_or_name}: world file not found (shipped worlds: {known})")


def load_world(path_or_name: str | Path) -> World:
    """Load and validate a world file; raises WorldError naming file, line and key."""
    path = resolve_world_path(path_or_name)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise FileNotFoundError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise WorldError(
            f"{path}:{line}: <file>: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset "
            f"{exc.start})"
        ) from None
    return parse_world(text, str(path), path)


def parse_world(text: str, file: str = "<string>", path: Path | None = None) -> World:
    """Validate world-file text into a World (``file`` names it in errors)."""
    try:
        return _parse_world(text, file, path)
    except WorldError as exc:  # names and keys from the file may hold newlines: keep one line
        raise WorldError(_one_line(str(exc))) from None


_MAX_DEPTH = 32
"""Deepest nesting of lists and mappings a world file may have (the shipped ones use 4)."""

_MAX_MAGNITUDE = 1e12
"""Largest number a world file may hold: beyond it geometry overflows (a 1e12 m bridge is a typo)."""


def _one_line(msg: str) -> str:
    """``msg`` with line breaks and other control characters escaped."""
    return "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in msg)


def _compose(text: str, file: str) -> yaml.Node | None:
    """The YAML node tree of ``text``; a YAML error, an anchor or alias (refused before it is
    expanded, see ``NoAliasLoader``) or absurd nesting is a one-line WorldError."""
    try:
        return yaml.compose(text, Loader=NoAliasLoader)
    except AliasRefused as exc:
        raise WorldError(
            f"{file}:{exc.line}: <yaml>: anchors and aliases are not allowed "
            f"in world files ({exc}); write the value out"
        ) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else 1
        if isinstance(exc, yaml.reader.ReaderError):
            line = text[: exc.position].count("\n") + 1
            reason = f"unacceptable character #x{int(exc.character):04x}: {exc.reason}"  # type: ignore[call-overload]
        else:
            reason = getattr(exc, "problem", None) or str(exc)
        reason = " ".join(str(reason).split())
        raise WorldError(f"{file}:{line}: <yaml>: not valid YAML ({reason})") from None
    except RecursionError:
        raise WorldError(f"{file}:1: <yaml>: nested too deeply") from None


def _check_scalars(root: yaml.Node, file: str) -> None:
    """Construct every scalar once, so an explicitly tagged one that is no value of its tag
    (``!!float null``, ``!!int abc``, ``!!bool maybe``) or a number too large for geometry is a
    WorldError naming its line; int, float and bool scalars are rewritten in canonical form so
    that later validation reads them back the same. Nesting deeper than ``_MAX_DEPTH`` (block
    style, or through aliases) is refused too."""
    constructor = yaml.constructor.SafeConstructor()
    seen: set[int] = set()
    stack: list[tuple[yaml.Node, str, int]] = [(root, "<top>", 0)]
    while stack:
        node, where, depth = stack.pop()
        if id(node) in seen:
            continue
        seen.add(id(node))
        line = node.start_mark.line + 1
        if depth > _MAX_DEPTH:
            raise WorldError(f"{file}:{line}: {where}: nested more than {_MAX_DEPTH} deep")
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                key = str(k.value) if isinstance(k, yaml.ScalarNode) else "<key>"
                stack.append((k, where, depth + 1))
                stack.append((v, key if where == "<top>" else f"{where}.{key}", depth + 1))
            continue
        if isinstance(node, yaml.SequenceNode):
            for i, v in enumerate(node.value):
                stack.append((v, f"{where}[{i}]", depth + 1))
            continue
        tag = node.tag.rsplit(":", 1)[-1]
        try:
            value = constructor.construct_object(node)
        except Exception as exc:  # any failure to read one scalar is that scalar's fault
            reason = getattr(exc, "problem", None) or type(exc).__name__
            raise WorldError(
                f"{file}:{line}: {where}: cannot read {node.value!r} as {tag} ({reason})"
            ) from None
        if node.tag == "tag:yaml.org,2002:bool":
            node.value = "true" if value else "false"
        elif node.tag in ("tag:yaml.org,2002:int", "tag:yaml.org,2002:float"):
            finite = not isinstance(value, float) or math.isfinite(value)
            if isinstance(value, (int, float)) and finite:
                if abs(value) > _MAX_MAGNITUDE:
                    shown = node.value if len(node.value) <= 24 else node.value[:20] + "..."
                    raise WorldError(
                        f"{file}:{line}: {where}: number {shown} is too large "
                        f"(more than {_MAX_MAGNITUDE:g})"
                    )
            node.value = repr(value) if isinstance(value, int) else _float_text(value)


def _float_text(value: float) -> str:
    """A float as YAML reads it back (``.nan``, ``.inf``, ``1.0e+20``)."""
    if math.isnan(value):
        return ".nan"
    if math.isinf(value):
        return ".inf" if value > 0 else "-.inf"
    text = repr(float(value))
    if "e" in text and "." not in text.split("e")[0]:
        mant, exp = text.split("e")
        text = f"{mant}.0e{exp}"
    return text


def _parse_world(text: str, file: str, path: Path | None) -> World:
    root = _compose(text, file)
    if root is None:
        raise WorldError(f"{file}:1: <top>: empty world file")
    _check_scalars(root, file)
    top = _Map(_Ctx(root, file, ""), _TOP)
    name = top.string("name", Path(file).stem)
    seed = top.integer("seed", 0)
    if seed < 0:
        raise top.sub("seed").error(f"must be >= 0, got {seed}")
    low_texture = top.boolean("low_texture", False)
    faults: dict[str, Any] = {}
    if top.has("faults"):
        c = top.sub("faults")
        if not isinstance(c.node, yaml.MappingNode):
            raise c.error(f"expected a mapping, got {_kind(c.node)}")
        try:
            faults = yaml.safe_load(yaml.serialize(c.node)) or {}
        except (yaml.YAMLError, TypeError, ValueError) as exc:  # e.g. an unhashable key
            reason = " ".join(str(getattr(exc, "problem", None) or exc).split())
            raise c.error(f"cannot read the faults mapping ({reason})") from None
    reachability: dict[str, Any] = {}
    if top.has("reachability"):
        c = top.sub("reachability")
        if not isinstance(c.node, yaml.MappingNode):
            raise c.error(f"expected a mapping, got {_kind(c.node)}")
        try:
            reachability = yaml.safe_load(yaml.serialize(c.node)) or {}
        except (yaml.YAMLError, TypeError, ValueError) as exc:
            reason = " ".join(str(getattr(exc, "problem", None) or exc).split())
            raise c.error(f"cannot read the reachability mapping ({reason})") from None
    if not top.has("bridge"):
        raise top.missing("bridge")
    bridge = _Map(top.sub("bridge"), _BRIDGE)
    if not bridge.has("deck"):
        raise bridge.missing("deck")
    dm = _Map(bridge.sub("deck"), _DECK)
    deck = Deck(
        dm.number("x", 0.0),
        dm.number("y", 0.0),
        dm.number("length", positive=True),
        dm.number("width", positive=True),
        dm.number("thickness", 0.8, positive=True),
        dm.number("soffit", positive=True),
        math.radians(dm.number("yaw_deg", 0.0)),
    )
    if deck.soffit < 0.5:
        raise dm.sub("soffit").error(f"a soffit of {deck.soffit} m leaves no room for a robot")
    beams = []
    for bc in bridge.seq("beams"):
        bm = _Map(bc, _BEAM)
        beam = Beam(
            bm.number("x"),
            bm.number("y"),
            bm.number("length", positive=True),
            bm.number("width", positive=True),
            bm.number("depth", positive=True),
            math.radians(bm.number("yaw_deg", 0.0)),
        )
        if beam.depth >= deck.soffit - 0.3:
            raise bm.sub("depth").error(
                f"beam depth {beam.depth} m reaches within 0.3 m of the floor (soffit {deck.soffit} m)"
            )
        beams.append(beam)
    columns: list[Column] = []
    column_ctx: list[_Ctx] = []
    round_default_yaw: list[int] = []  # round columns without yaw_deg: the robot's start yaw
    for i, cc in enumerate(bridge.seq("columns")):
        cm = _Map(cc, _COLUMN)
        shape = cm.string("shape", "box")
        if shape not in ("box", "round"):
            raise cm.sub("shape").error(f"unknown column shape {shape!r} (expected box or round)")
        if shape == "round":
            for bad in ("width", "depth"):
                if cm.has(bad):
                    raise cm.sub(bad).error("a round column takes diameter, not width/depth")
            width = depth = cm.number("diameter", positive=True)
            if not cm.has("yaw_deg"):
                round_default_yaw.append(i)
        else:
            if cm.has("diameter"):
                raise cm.sub("diameter").error(
                    "a box column takes width and depth, not diameter (shape: round has one)"
                )
            width, depth = cm.number("width", positive=True), cm.number("depth", positive=True)
        col = Column(
            cm.string("id", f"C{i + 1}"),
            cm.number("x"),
            cm.number("y"),
            width,
            depth,
            math.radians(cm.number("yaw_deg", 0.0)),
            cm.number("height", deck.soffit, positive=True),
            shape,
        )
        if col.height > deck.soffit + 1e-9:
            raise cm.sub("height").error(
                f"column height {col.height} m is above the deck soffit ({deck.soffit} m)"
            )
        if any(c.id == col.id for c in columns):
            raise cc.error(f"duplicate column id {col.id!r}")
        columns.append(col)
        column_ctx.append(cc)
    if not columns:
        raise WorldError(
            f"{file}:{bridge.ctx.line}: bridge.columns: a world needs at least one column"
        )
    rails = bridge.boolean("rails", False)

    clutter: list[Clutter] = []
    clutter_ctx: list[_Ctx] = []
    for kc in top.seq("clutter"):
        km = _Map(kc, _CLUTTER)
        kind = km.string("type")
        if kind not in ("box", "cylinder"):
            raise km.sub("type").error(f"unknown clutter type {kind!r} (expected box or cylinder)")
        label_name = km.string("label", "nonbridge")
        if label_name not in LABEL_NAMES or label_name == "unlabeled":
            raise km.sub("label").error(
                f"unknown label {label_name!r} (expected one of {', '.join(LABEL_NAMES[1:])})"
            )
        if kind == "box":
            for bad in ("radius", "height"):
                if km.has(bad):
                    raise km.sub(bad).error("a box takes size: [x, y, z], not radius/height")
            if not km.has("size"):
                raise km.missing("size")
            sc = km.sub("size")
            if not isinstance(sc.node, yaml.SequenceNode) or len(sc.node.value) != 3:
                raise sc.error("expected a list of three positive numbers [x, y, z]")
            numeric = ("tag:yaml.org,2002:int", "tag:yaml.org,2002:float")
            if not all(isinstance(n, yaml.ScalarNode) and n.tag in numeric for n in sc.node.value):
                raise sc.error("expected a list of three positive numbers [x, y, z]")
            size = tuple(float(yaml.safe_load(n.value)) for n in sc.node.value)
            if not all(math.isfinite(v) and v > 0 for v in size):
                raise sc.error("expected a list of three positive numbers [x, y, z]")
        else:
            if km.has("size"):
                raise km.sub("size").error("a cylinder takes radius and height, not size")
            r = km.number("radius", positive=True)
            size = (2 * r, 2 * r, km.number("height", positive=True))
        clutter.append(
            Clutter(
                kind,
                km.number("x"),
                km.number("y"),
                (size[0], size[1], size[2]),
                math.radians(km.number("yaw_deg", 0.0)),
                int(Label[label_name.upper()]),
            )
        )
        clutter_ctx.append(kc)

    robot = RobotStart("burger", 0.0, 0.0, 0.0)
    robot_ctx = top.ctx
    if top.has("robot"):
        robot_ctx = top.sub("robot")
        rm = _Map(robot_ctx, _ROBOT)
        model = rm.string("model", "burger")
        if model.lower().replace("-", "_") not in ("burger", "waffle_pi", "waffle"):
            raise rm.sub("model").error(f"unknown model {model!r} (expected burger or waffle_pi)")
        robot = RobotStart(
            model, rm.number("x", 0.0), rm.number("y", 0.0), math.radians(rm.number("yaw_deg", 0.0))
        )
    camera = CameraConfig()
    if top.has("camera"):
        cm2 = _Map(top.sub("camera"), _CAMERA)
        w, h = cm2.integer("width", 640), cm2.integer("height", 480)
        for key, value in (("width", w), ("height", h)):
            if not 16 <= value <= 4096:
                raise cm2.sub(key).error(f"must be between 16 and 4096 pixels, got {value}")
        hfov = cm2.number("hfov_deg", 60.0)
        if not 10.0 <= hfov <= 150.0:
            raise cm2.sub("hfov_deg").error(f"must be between 10 and 150 degrees, got {hfov}")
        camera = CameraConfig(w, h, math.radians(hfov), cm2.number("rate_hz", 30.0, positive=True))

    for i in round_default_yaw:
        # a round column has no axes of its own: its quadrant views default to the axes the
        # mission maps in (the robot's start heading), see docs/simulator.md
        columns[i] = replace(columns[i], yaw_rad=robot.yaw_rad)
    world = World(
        name,
        seed,
        deck,
        tuple(beams),
        tuple(columns),
        rails,
        tuple(clutter),
        robot,
        camera,
        low_texture,
        path,
        faults,
        reachability,
    )
    _check_geometry(world, column_ctx, clutter_ctx, robot_ctx)
    return world


def _check_geometry(
    world: World, column_ctx: list[_Ctx], clutter_ctx: list[_Ctx], robot_ctx: _Ctx
) -> None:
    """Reject impossible worlds: columns off the deck, overlapping bodies, robot inside a body."""
    deck_poly = deck_footprint(world.deck)
    bodies: list[tuple[str, np.ndarray, _Ctx]] = []
    for col, ctx in zip(world.columns, column_ctx):
        poly = column_footprint(col)
        if not all(point_in_polygon(p, deck_poly) for p in poly):
            raise ctx.error(f"column {col.id} at ({col.x}, {col.y}) is not under the deck")
        bodies.append((f"column {col.id}", poly, ctx))
    for i, (cl, ctx) in enumerate(zip(world.clutter, clutter_ctx)):
        bodies.append((f"clutter[{i}] ({cl.type})", clutter_footprint(cl), ctx))
    for i in range(len(bodies)):
        for j in range(i):
            if polygons_overlap(bodies[i][1], bodies[j][1]):
                raise bodies[i][2].error(f"{bodies[i][0]} overlaps {bodies[j][0]}")
    from robots.spec import TurtleBot3Spec

    radius = TurtleBot3Spec.by_name(world.robot.model).footprint_radius_m
    robot_poly = circle_polygon(world.robot.x, world.robot.y, radius)
    for what, poly, _ in bodies:
        if polygons_overlap(robot_poly, poly):
            raise robot_ctx.error(
                f"robot start ({world.robot.x}, {world.robot.y}) with radius {radius} m is inside "
                f"or touching {what}"
            )
