"""What a tree file may set on a node: its ports and constructor arguments (``PARAMS``), and
the check of a constant against its declaration (type, finite, range)."""

from __future__ import annotations

import inspect
import math
import typing
from typing import Any

import py_trees
from py_trees.ports import PortInformation

from behaviors.base import range_problem
from trees.source import TreeError, XNode


def node_params(cls: type) -> dict[str, PortInformation]:
    """Constructor arguments a tree may set on ``cls`` (constants): its ``PARAMS`` declaration,
    else read from the constructor's signature."""
    declared = getattr(cls, "PARAMS", None)
    if declared is not None:
        return dict(declared)
    if not (
        issubclass(cls, py_trees.decorators.Decorator)
        or issubclass(cls, py_trees.composites.Composite)
    ):
        return {}
    init = getattr(cls, "__init__")  # noqa: B009 - mypy: no unsound instance access
    try:
        hints = typing.get_type_hints(init)
    except Exception:
        hints = {}
    skip = {"self", "name", "child", "children", "kwargs", "args", "behaviour_class_name"}
    out: dict[str, PortInformation] = {}
    for p in inspect.signature(cls).parameters.values():
        if p.name in skip or p.kind in (p.VAR_KEYWORD, p.VAR_POSITIONAL):
            continue
        default = None if p.default is inspect.Parameter.empty else p.default
        out[p.name] = PortInformation(
            data_type=hints.get(p.name, str), required=default is None, default_value=default
        )
    return out


def _type_name(t: Any) -> str:
    return getattr(t, "__name__", str(t))


def check_value(node: XNode, attr: str, value: str, info: PortInformation) -> None:
    """A constant in the file against its port: type, finiteness, range."""
    data_type = info.data_type
    if data_type in (typing.Any, object) or not isinstance(data_type, type):
        return
    if data_type is bool:
        if value.strip().lower() not in ("true", "false", "1", "0"):
            raise TreeError(f'{node.where()}: {attr}="{value}" is not a bool (true/false)')
        return
    if data_type is str:
        return
    if data_type in (int, float):
        try:
            number = data_type(value)
        except ValueError:
            raise TreeError(
                f'{node.where()}: {attr}="{value}" is not a {data_type.__name__}'
            ) from None
        if isinstance(number, float) and not math.isfinite(number):
            raise TreeError(f"{node.where()} port {attr}: expected a finite number, got '{value}'")
        problem = range_problem(info, number)
        if problem:
            raise TreeError(f"{node.where()} port {attr}: {problem}, got '{value}'")
        return
    from py_trees.ports_utils import convert_str_to_type

    ok, _ = convert_str_to_type(value, data_type)
    if not ok:
        raise TreeError(
            f'{node.where()}: {attr}="{value}" is a constant, but port type {_type_name(data_type)} '
            "must come from the blackboard ({key})"
        )
