"""The mission's configuration tree: one typed dataclass per section, defaults in one place.

The sections reuse the modules' own parameter dataclasses (``MissionParams``, ``SlamParams``,
``MappingParams``, ``GridParams``, ``NavParams``, ``SimParams``, ``VizParams``); the switches
that belong to no module live in the small ``*Params`` sections below. ``MissionConfig`` is the
tree: a few top-level keys (what is run, for how long) and one field per section. A section type
names its tuning ``*Params``; the tree alone is a ``*Config``.

User input reaches the tree in three ways, each checked against the field's declared type with
one-line errors that name the key (``ConfigError``, a ``ValueError``): a YAML file
(``load_file``), dotted ``section.key=value`` strings (``parse_set``), and Python values from
callers (``build``). ``dump_yaml`` writes the whole resolved tree with the commit; every run
folder keeps it as ``config.yaml`` (``write_config``) and ``--resume`` reads it back
(``read_run_config``, ``check_resume``).
"""

from __future__ import annotations

import ast
import dataclasses
import difflib
import functools
import inspect
import math
import os
import textwrap
import types
import typing
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from behaviors.world_model import MissionParams
from executive.io.provenance import git_commit
from executive.viz import VizParams
from mapping.dense import DenseParams
from mapping.grid import GridParams
from mapping.mapper import MappingParams
from navigation.navigator import NavParams
from perception.slam import SlamParams
from sim.robot import SimParams

DEFAULT_TREE = "inspect_columns"
DEFAULT_WORLD = "viaduct_6"
MIN_SIDE_PX = 32
"""Smallest camera side accepted: below it ORB's 8-level pyramid has nothing to detect on."""
MAX_SIDE_PX = 4096
"""Largest camera side accepted: a 4096 x 4096 frame is ~400x the ray cast of 320 x 240."""
CONFIG_FILE = "config.yaml"
"""Name of the resolved configuration in a run folder."""


class ConfigError(ValueError):
    """A configuration input that is refused; its message is one line naming the key."""


# --- the sections that belong to no module ---------------------------------------------------
@dataclass(frozen=True)
class SegmentationParams:
    """Which segmenter labels the camera images."""

    kind: Literal["model", "oracle", "none"] = "model"
    """``model`` (the shipped network), ``oracle`` (the simulator's ground-truth labels) or
    ``none`` (no labels: columns are found by the geometric cue alone, ``mapping.geometry``)."""
    model_path: Path | None = None
    """ONNX model file (None: the shipped ``perception/models`` one)."""
    threads: int = 2
    """CPU threads of the network. It runs beside SLAM tracking (``behaviors.perception``); on an
    idle 2-core machine two threads still give the shorter step (docs/results/perception_speed.md),
    1 is the better choice when several missions share the cores."""

    def __post_init__(self) -> None:
        if self.threads < 1:
            raise ConfigError(f"segmentation.threads {self.threads}: must be >= 1")


@dataclass(frozen=True)
class DepthParams:
    """Column and obstacle evidence from sampled depth pixels (``mapping.dense``)."""

    enabled: bool = True
    """Depth voxels take label votes beside the SLAM points: plain faces where ORB finds no
    corners still get mapped."""
    live_obstacles: bool = True
    """The navigation grid marks what the depth camera sees now (within
    ``mission.live_obstacle_range_m``) even where the robot drove before (needs ``enabled``)."""
    sampling: DenseParams = field(default_factory=DenseParams)
    """How the depth image is sampled and binned."""


@dataclass(frozen=True)
class RobotParams:
    """The robot that drives the mission."""

    kind: Literal["sim", "ros2"] = "sim"
    """``sim`` (the embedded simulator) or ``ros2`` (a TurtleBot3 through ROS 2)."""
    model: Literal["burger", "waffle_pi"] | None = None
    """TurtleBot3 model in the simulator (None: the world file's ``robot.model``)."""
    width: int | None = None
    """Camera width in pixels (sim; None: the world file's, or from ``height`` and its aspect)."""
    height: int | None = None
    """Camera height in pixels (sim; None: the world file's, or from ``width`` and its aspect)."""
    faults: str | None = None
    """Fault injection spec (sim; ``sim.faults``), added to the world file's ``faults:``."""
    sim: SimParams = field(default_factory=SimParams)
    """The simulator's physics, noise and renderer settings."""

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            v = getattr(self, name)
            if v is not None and not MIN_SIDE_PX <= v <= MAX_SIDE_PX:
                raise ConfigError(
                    f"robot.{name} {v}: must be {MIN_SIDE_PX} to {MAX_SIDE_PX} pixels"
                )
        if self.sim.render_threads < 1:
            raise ConfigError(f"robot.sim.render_threads {self.sim.render_threads}: must be >= 1")


@dataclass(frozen=True)
class ViewParams:
    """The live view (rerun) and the tree printout."""

    mode: Literal["off", "serve", "rrd"] = "off"
    """``off``, ``serve`` (web viewer) or ``rrd`` (a recording to ``rrd_path``)."""
    rrd_path: Path | None = None
    """Recording file of ``rrd`` mode."""
    tree_display: bool = False
    """Print py_trees' unicode tree to the terminal each time it changes."""
    log: VizParams = field(default_factory=VizParams)
    """How much the live view logs."""

    def __post_init__(self) -> None:
        if self.mode == "rrd" and self.rrd_path is None:
            raise ConfigError("viz.mode rrd needs viz.rrd_path")


# --- the tree --------------------------------------------------------------------------------
@dataclass(frozen=True)
class MissionConfig:
    """One mission: what runs, for how long, and every section's settings."""

    tree: str = DEFAULT_TREE
    """Tree file or shipped tree name."""
    world: str = DEFAULT_WORLD
    """World file or shipped world name (sim)."""
    seed: int = 0
    """Simulation seed (odometry and camera noise, fault timing)."""
    max_sim_time_s: float = 1800.0
    """End the mission (outcome ``timeout``) after this much robot time (per run segment)."""
    images_per_face: int = 3
    """Faces with this many images count as done when resuming."""
    tick_s: float = 0.1
    """Tick period on the robot clock (10 Hz)."""
    progress: bool = True
    """Print a progress line every ``progress_period_s`` of robot time."""
    progress_period_s: float = 10.0
    """Robot time between two progress lines."""
    mission: MissionParams = field(default_factory=MissionParams)
    slam: SlamParams = field(default_factory=lambda: SlamParams(compass=True))
    """The SLAM; missions take their yaw from the walls in view (``compass``) by default, off
    for a bridge whose piers turn."""
    segmentation: SegmentationParams = field(default_factory=SegmentationParams)
    mapping: MappingParams = field(default_factory=MappingParams)
    dense: DepthParams = field(default_factory=DepthParams)
    grid: GridParams = field(default_factory=GridParams)
    navigation: NavParams = field(default_factory=lambda: NavParams(max_w_radps=0.8))
    """The navigator; missions cap the yaw rate at 0.8 rad/s (fast turns lose visual tracking,
    paper), recoveries included."""
    robot: RobotParams = field(default_factory=RobotParams)
    viz: ViewParams = field(default_factory=ViewParams)
    out: Path = Path("out/run")
    """The run folder (``--out``; not part of ``config.yaml``)."""
    resume: bool = False
    """Continue the mission in ``out`` (``--resume``; not part of ``config.yaml``)."""
    bag: Path | None = None
    """Record the run's sensor data, commands and events into this rosbag2 ``.mcap`` file
    (``--bag``, docs/record-replay.md; not part of ``config.yaml``)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", Path(self.out))
        if not self.mission.standoff_m > 0:
            raise ConfigError(f"mission.standoff_m {self.mission.standoff_m}: must be > 0")
        for name in ("max_sim_time_s", "tick_s", "progress_period_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} {getattr(self, name)}: must be > 0")
        if self.images_per_face < 1:
            raise ConfigError(f"images_per_face {self.images_per_face}: must be >= 1")


RUNTIME_KEYS = ("out", "resume", "bag")
"""Top-level fields given by the command (``--out``, ``--resume``), not by a configuration."""
ALIASES: dict[str, tuple[str, ...]] = {
    "standoff_m": ("mission.standoff_m",),
    "segmenter": ("segmentation.kind",),
    "width": ("robot.width",),
    "height": ("robot.height",),
    "faults": ("robot.faults",),
    "threads": ("robot.sim.render_threads", "segmentation.threads"),
    "max_w_radps": ("navigation.max_w_radps",),
    "dense_points": ("dense.enabled",),
    "live_obstacles": ("dense.live_obstacles",),
    "planar_slam": ("slam.planar_prior",),
    "compass_slam": ("slam.compass",),
    "rrd_path": ("viz.rrd_path",),
    "tree_display": ("viz.tree_display",),
}
"""The flat names of the configuration before it had sections (docs, benchmarks and campaigns
pass them to ``--set``); each stands for the keys it lists."""
SECTION_ALIASES: dict[str, str] = {"robot": "robot.kind", "viz": "viz.mode"}
"""Sections whose old flat name took a plain value (``robot=ros2``, ``viz=rrd``)."""
INF_ALLOWED = ("mission.grid_memory_s",)
"""Keys for which ``inf`` means something (forever); every other float must be finite."""
RESUME_MAY_CHANGE = (
    "max_sim_time_s",
    "progress",
    "progress_period_s",
    "segmentation.threads",
    "robot.sim.render_threads",
    "viz.",
)
"""Keys (or section prefixes) a resumed run may set differently from its ``config.yaml``: the
time budget of the new segment, output verbosity, the live view and CPU threads change nothing
the run folder already holds."""
PRESETS: dict[str, dict[str, Any]] = {
    "quick": {"robot.width": 320, "robot.height": 240},
    "lab": {"tree": "lab_scale", "mission.standoff_m": 0.35, "robot.model": "waffle_pi"},
}
"""Named sets of keys (``--preset``): ``quick`` renders 320x240 (about 4x faster frames than the
paper's 640x480); ``lab`` is the paper's 1/3-scale laboratory set-up as ``trees/lab_scale.xml``
has it (0.35 m stand-off, slow approach) on a Waffle Pi."""


# --- the type of a key -----------------------------------------------------------------------
@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _is_section(tp: Any) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


def _field_type(path: tuple[str, ...]) -> Any:
    """Declared type of a dotted path into the tree (KeyError when there is no such field)."""
    tp: Any = MissionConfig
    for name in path:
        if not _is_section(tp) or name not in {f.name for f in dataclasses.fields(tp)}:
            raise KeyError(".".join(path))
        tp = _hints(tp)[name]
    return tp


def all_keys(cls: type = MissionConfig, prefix: str = "") -> list[str]:
    """Every leaf key of the tree, dotted, in declaration order (runtime keys left out)."""
    keys = []
    for f in dataclasses.fields(cls):
        if not prefix and f.name in RUNTIME_KEYS:
            continue
        tp = _hints(cls)[f.name]
        if _is_section(tp):
            keys += all_keys(tp, f"{prefix}{f.name}.")
        else:
            keys.append(prefix + f.name)
    return keys


def type_name(tp: Any) -> str:
    """A key's type as the errors and the docs write it."""
    origin = typing.get_origin(tp)
    if origin is Literal:
        return " | ".join(str(a) for a in typing.get_args(tp))
    if origin in (typing.Union, types.UnionType):
        return " | ".join("none" if a is type(None) else type_name(a) for a in typing.get_args(tp))
    if origin is tuple:
        return "tuple[" + ", ".join(type_name(a) for a in typing.get_args(tp)) + "]"
    return {bool: "bool", int: "int", float: "float", str: "str", Path: "path"}.get(
        tp, getattr(tp, "__name__", str(tp))
    )


def resolve_key(key: str, source: str = "--set", runtime: bool = False) -> tuple[str, ...]:
    """The canonical dotted keys a user's key stands for (an alias may stand for several)."""
    key = key.strip()
    if key in ALIASES:
        return ALIASES[key]
    if key in SECTION_ALIASES:
        return (SECTION_ALIASES[key],)
    if key in RUNTIME_KEYS:
        if runtime:
            return (key,)
        raise ConfigError(f"{source} {key}: given by the command (--{key}), not a configuration")
    try:
        tp = _field_type(tuple(key.split(".")))
    except KeyError:
        known = all_keys() + list(ALIASES)
        close = difflib.get_close_matches(key, known, n=1, cutoff=0.6)
        hint = f" (did you mean {close[0]}?)" if close else " (bridge-inspect run --list-keys)"
        raise ConfigError(f"{source} {key}: unknown key{hint}") from None
    if _is_section(tp):
        first = all_keys(tp, key + ".")[0]
        raise ConfigError(f"{source} {key}: a section, not a key; name one of its keys ({first})")
    return (key,)


# --- values ----------------------------------------------------------------------------------
_TRUE = ("true", "yes", "1")
_FALSE = ("false", "no", "0")


@dataclass(frozen=True)
class _Where:
    """Where a value came from, for its error: ``--set compass_slam`` stands for slam.compass."""

    key: str
    """The canonical dotted key."""
    source: str = "--set"
    given: str | None = None
    """The name the user wrote when it was an alias."""
    flag: bool = False
    """``source`` is a command-line flag that stands for ``key`` (``--seed``)."""

    def error(self, value: object, expected: str) -> ConfigError:
        if self.flag:
            return ConfigError(f"{self.source} {value}: expected {expected} ({self.key})")
        name = self.given or self.key
        note = f" for {self.key}" if self.given and self.given != self.key else ""
        return ConfigError(f"{self.source} {name}={value}: expected {expected}{note}")


def parse_value(text: str, tp: Any, key: str, source: str = "--set") -> Any:
    """The value of ``key`` written as ``text``, parsed by its declared type ``tp``."""
    return _parse(text, tp, _Where(key, source))


def _parse(text: str, tp: Any, at: _Where) -> Any:
    s = text.strip()
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        members = [a for a in typing.get_args(tp) if a is not type(None)]
        if s.lower() in ("none", "null", "~"):
            return None
        for a in members:
            try:
                return _parse(text, a, at)
            except ConfigError:
                if len(members) == 1:
                    raise
        raise at.error(text, type_name(tp))
    if origin is Literal:
        if s in typing.get_args(tp):
            return s
        raise at.error(text, "one of " + ", ".join(map(str, typing.get_args(tp))))
    if origin is tuple:
        args = typing.get_args(tp)
        parts = [p for p in s.strip("()[]").replace("x", ",").split(",") if p.strip()]
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_parse(p, args[0], at) for p in parts)
        if len(parts) != len(args):
            example = ",".join("1" for _ in args)
            raise at.error(text, f"{len(args)} values like {example} ({type_name(tp)})")
        return tuple(_parse(p, a, at) for p, a in zip(parts, args))
    if tp is bool:
        if s.lower() in _TRUE:
            return True
        if s.lower() in _FALSE:
            return False
        raise at.error(text, "a boolean (true/false/yes/no/1/0)")
    if tp is int:
        try:
            return int(s)
        except ValueError:
            raise at.error(text, "an integer") from None
    if tp is float:
        try:
            v = float(s)
        except ValueError:
            raise at.error(text, "a number") from None
        return _finite(v, at, text)
    if tp is str:
        return text
    if tp is Path and s:
        return Path(s)
    raise at.error(text, type_name(tp))


def _finite(v: float, at: _Where, shown: object) -> float:
    if math.isnan(v) or (math.isinf(v) and at.key not in INF_ALLOWED):
        raise at.error(shown, "a finite number")
    return v


def check_value(value: Any, tp: Any, key: str, source: str = "--set") -> Any:
    """A Python or YAML value for ``key``: strings are parsed by type, others must be of it."""
    return _check(value, tp, _Where(key, source))


def check_flag(flag: str, key: str, text: str) -> Any:
    """The value of a command-line flag that stands for ``key`` (``--seed 3`` for ``seed``)."""
    return _check(text, key_type(key), _Where(key, flag, flag=True))


def key_type(key: str) -> Any:
    """The declared type of a canonical dotted key."""
    return _field_type(tuple(key.split(".")))


def _check(value: Any, tp: Any, at: _Where) -> Any:
    if isinstance(value, str) and tp is not str:
        return _parse(value, tp, at)
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None:
            return None
        for a in (a for a in typing.get_args(tp) if a is not type(None)):
            try:
                return _check(value, a, at)
            except ConfigError:
                if _is_section(a) and isinstance(value, Mapping):
                    raise  # the block's own error names the key inside it
    elif origin is Literal:
        if value is False and "off" in typing.get_args(tp):
            return "off"  # YAML 1.1 reads an unquoted off as false
        if not isinstance(value, bool) and value in typing.get_args(tp):
            return value
    elif origin is tuple:
        args = typing.get_args(tp)
        if isinstance(value, (list, tuple)):
            if len(args) == 2 and args[1] is Ellipsis:
                return tuple(_check(v, args[0], at) for v in value)
            if len(value) == len(args):
                return tuple(_check(v, a, at) for v, a in zip(value, args))
    elif tp is bool:
        if isinstance(value, bool):
            return value
    elif tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return _finite(float(value), at, value)
    elif tp is Path:
        if isinstance(value, os.PathLike):
            return Path(value)
    elif tp is str and isinstance(value, str):
        return value
    elif _is_section(tp):  # a parameter block held by value (``mapping.box.circle``)
        if isinstance(value, tp):
            return value
        if isinstance(value, Mapping):
            fields = {f.name: f for f in dataclasses.fields(tp)}
            unknown = [k for k in value if k not in fields]
            if unknown:
                raise ConfigError(
                    f"{at.source} {at.key}.{unknown[0]}: no such key (keys: {', '.join(fields)})"
                )
            hints = _hints(tp)
            checked = {
                k: _check(v, hints[k], _Where(f"{at.key}.{k}", at.source)) for k, v in value.items()
            }
            try:
                return tp(**checked)
            except (TypeError, ValueError) as exc:
                raise ConfigError(f"{at.source} {at.key}: {exc}") from None
    raise at.error(_show(value), type_name(tp))


# --- building the tree -----------------------------------------------------------------------
def _replace(obj: Any, changes: Mapping[str, Any], source: str, prefix: str = "") -> Any:
    """``obj`` with the dotted ``changes`` below it, each section rebuilt once (so that a check
    across two keys, such as ``viz.mode`` rrd with ``viz.rrd_path``, sees both)."""
    here: dict[str, Any] = {}
    below: dict[str, dict[str, Any]] = {}
    for key, value in changes.items():
        head, dot, rest = key.partition(".")
        if dot:
            below.setdefault(head, {})[rest] = value
        else:
            here[head] = value
    for head, sub in below.items():
        here[head] = _replace(getattr(obj, head), sub, source, f"{prefix}{head}.")
    if not here:
        return obj
    try:
        return dataclasses.replace(obj, **here)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    except ValueError as exc:
        section = prefix.rstrip(".") or "top level"
        raise ConfigError(f"{source}: {section}: {exc}") from None


def apply(base: MissionConfig, values: Mapping[str, Any], source: str = "--set") -> MissionConfig:
    """``base`` with canonical dotted ``values`` (already typed) set; a section that refuses
    the combination (its own checks) is one line naming the section and why."""
    cfg: MissionConfig = _replace(base, values, source)
    return cfg


def build(
    values: Mapping[str, Any] | None = None,
    base: MissionConfig | None = None,
    source: str = "MissionConfig",
) -> MissionConfig:
    """The tree with ``values`` set: dotted keys, old flat names or ``out``/``resume``; values
    typed or strings (parsed by type). For callers in Python (tests, ``eval``, benchmarks)."""
    return apply(base or MissionConfig(), typed(values or {}, source, runtime=True), source)


_RUNTIME_TYPES: dict[str, Any] = {"out": Path, "resume": bool, "bag": Path | None}


def typed(
    values: Mapping[str, Any], source: str = "--set", runtime: bool = False
) -> dict[str, Any]:
    """Canonical dotted key -> typed value for user keys and values."""
    out: dict[str, Any] = {}
    for key, value in values.items():
        given = str(key).strip()
        for canon in resolve_key(given, source, runtime):
            tp = _RUNTIME_TYPES.get(canon) or _field_type(tuple(canon.split(".")))
            out[canon] = _check(value, tp, _Where(canon, source, given))
    return out


def parse_set(items: Iterable[str], source: str = "--set") -> dict[str, Any]:
    """``section.key=value`` strings to canonical dotted keys with typed values."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"{source} {item!r}: expected KEY=VALUE, e.g. slam.compass=false")
        out.update(typed({key.strip(): value}, source))
    return out


def flatten(data: Mapping[str, Any], source: str, prefix: str = "") -> dict[str, Any]:
    """A nested mapping (a YAML file) to dotted keys; every key is checked against the tree."""
    out: dict[str, Any] = {}
    for k, v in data.items():
        key = f"{prefix}{k}"
        if not isinstance(k, str):
            raise ConfigError(f"{source}: key {k!r} is not a name")
        if not prefix and k == "commit":
            continue  # provenance of a dumped configuration
        try:
            tp = _field_type(tuple(key.split(".")))
        except KeyError:
            tp = None
        if _is_section(tp):
            if not isinstance(v, Mapping):
                raise ConfigError(f"{source}: {key} is a section: expected a mapping of its keys")
            out.update(flatten(v, source, key + "."))
        else:
            out.update(typed({key: v}, source))
    return out


def load_file(path: str | os.PathLike) -> dict[str, Any]:
    """A YAML configuration file (any subset of the tree, sections nested) to typed values."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no such configuration file")
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f":{mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or "not valid YAML"
        raise ConfigError(f"{p}{where}: {problem}") from None
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{p}: expected a mapping of sections and keys")
    return flatten(data, str(p))


# --- writing and reading it back -------------------------------------------------------------
def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {
            f.name: _plain(getattr(value, f.name))
            for f in dataclasses.fields(value)
            if not (isinstance(value, MissionConfig) and f.name in RUNTIME_KEYS)
        }
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def plain(value: Any) -> Any:
    """A configuration value as YAML/JSON writes it (paths as text, tuples as lists)."""
    return _plain(value)


def to_dict(cfg: MissionConfig) -> dict[str, Any]:
    """The tree as nested plain values (every section, defaults included; no runtime keys)."""
    return _plain(cfg)


def dump_yaml(cfg: MissionConfig, commit: str | None = None) -> str:
    """``config.yaml``'s text: the commit and the full tree (``--config`` reads it back)."""
    head = (
        "# bridge-inspect mission configuration (docs/configuration.md); "
        "--config FILE reads it back\n"
    )
    body = yaml.safe_dump(
        {"commit": commit, **to_dict(cfg)}, sort_keys=False, default_flow_style=False
    )
    return head + body


def write_config(folder: str | os.PathLike, cfg: MissionConfig) -> Path:
    """Write ``folder/config.yaml`` atomically (temporary file, fsync, rename)."""
    from executive.io.tum import write_text_atomic

    path = Path(folder) / CONFIG_FILE
    write_text_atomic(path, dump_yaml(cfg, git_commit()))
    return path


def read_run_config(folder: str | os.PathLike) -> MissionConfig:
    """The configuration a run folder was made with (``--resume``)."""
    path = Path(folder) / CONFIG_FILE
    if not Path(folder).is_dir():
        raise FileNotFoundError(f"--resume: no such mission folder: {folder}")
    if not path.is_file():
        raise ConfigError(
            f"--resume {folder}: no {CONFIG_FILE} (a run from before configurations were saved); "
            "start a new run with --out, or repeat its settings in a --config file"
        )
    return apply(MissionConfig(), load_file(path), str(path))


def _may_change(key: str) -> bool:
    return any(key == k or (k.endswith(".") and key.startswith(k)) for k in RESUME_MAY_CHANGE)


def check_resume(
    saved: MissionConfig, requested: Iterable[tuple[str, Any, str]], folder: str | os.PathLike
) -> None:
    """Refuse a ``(key, value, source)`` that contradicts the run folder's configuration, unless
    the key is one of ``RESUME_MAY_CHANGE``; repeating the saved value is fine."""
    for key, value, source in requested:
        if _may_change(key):
            continue
        have = _get(saved, key)
        if value != have:
            raise ConfigError(
                f"{source}: {key}={_show(value)} contradicts {Path(folder) / CONFIG_FILE} "
                f"({key}={_show(have)}); --resume continues the run as it was (leave it out, or "
                "start a new run)"
            )


def _get(cfg: Any, key: str) -> Any:
    for name in key.split("."):
        cfg = getattr(cfg, name)
    return cfg


def _show(value: Any) -> str:
    return (
        "none" if value is None else str(value).lower() if isinstance(value, bool) else str(value)
    )


# --- documentation ---------------------------------------------------------------------------
@functools.cache
def field_docs(cls: type) -> dict[str, str]:
    """The docstrings written under a dataclass's fields (``name: type = default`` then
    ``\"\"\"doc\"\"\"``), read from its source."""
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError):
        return {}
    body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
    docs = {}
    for node, nxt in zip(body, [*body[1:], None]):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(nxt, ast.Expr)
            and isinstance(nxt.value, ast.Constant)
            and isinstance(nxt.value.value, str)
        ):
            docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def describe(cfg: MissionConfig | None = None) -> list[tuple[str, str, str, str]]:
    """``(key, type, default, doc)`` of every key; the defaults are ``cfg``'s (the tree's)."""
    cfg = cfg or MissionConfig()
    rows = []
    for key in all_keys():
        *parents, name = key.split(".")
        owner: Any = MissionConfig
        for p in parents:
            owner = _hints(owner)[p]
        value = _plain(_get(cfg, key))
        shown = yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()
        rows.append((key, type_name(_hints(owner)[name]), shown, field_docs(owner).get(name, "")))
    return rows


def markdown_table(
    cfg: MissionConfig | None = None,
    sections: Iterable[str] | None = None,
    max_depth: int | None = None,
    first_sentence: bool = True,
) -> str:
    """The keys as Markdown tables, one per section: all of them, or those of ``sections``
    (``""`` is the top level) down to ``max_depth`` dots (docs/configuration.md is made of it)."""
    wanted = None if sections is None else set(sections)
    out: list[str] = []
    section = None
    for key, tp, default, doc in describe(cfg):
        top = key.split(".")[0] if "." in key else ""
        if (wanted is not None and top not in wanted) or (
            max_depth is not None and key.count(".") > max_depth
        ):
            continue
        if top != section:
            section = top
            title = f"`{top}`" if top else "top level"
            owner = _hints(MissionConfig).get(top)
            what = f" ({owner.__name__})" if owner is not None else ""
            out += ["", f"### {title}{what}", "", "| key | type | default | meaning |"]
            out.append("|---|---|---|---|")
        doc = doc.replace("``", "`")
        if first_sentence and ". " in doc:
            doc = doc.split(". ")[0] + "."
        cell, tp_cell = doc.replace("|", "\\|"), tp.replace("|", "\\|")
        out.append(f"| `{key}` | {tp_cell} | `{default}` | {cell} |")
    return "\n".join(out).lstrip() + "\n"


DOC_SECTIONS = ("", "segmentation", "dense", "robot", "viz")
"""The sections docs/configuration.md tables in full (the others have their subsystem's page)."""

if __name__ == "__main__":  # the tables of docs/configuration.md
    print(markdown_table(sections=DOC_SECTIONS, max_depth=1), end="")
