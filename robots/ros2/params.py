"""Standard ROS arguments and parameters for the project's nodes.

``init_context`` hands ``--ros-args`` (``-r`` remaps, ``-p name:=value``, ``--params-file``, log
levels) to ``rclpy.init`` for a private context, turning rcl's parse errors into one line.
``declare_config`` declares one ROS parameter per field of a configuration dataclass, with the
dataclass's value as the default and the field's docstring as the description, and returns the
dataclass with whatever the command line or a params file overrode: a node's settings are then
visible to ``ros2 param list/get/describe`` and settable the ROS way.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import inspect
import os
import re
import sys
import tempfile
import textwrap
import types
import typing
from collections.abc import Iterable, Sequence
from typing import Any

PROGRAM = "bridge-inspect"
"""``argv[0]`` handed to rcl (it skips it when parsing)."""


def init_context(context: Any, ros_args: Sequence[str] = (), domain_id: int | None = None) -> None:
    """``rclpy.init`` on ``context`` with exactly ``ros_args`` (never this process's ``sys.argv``).

    Bad ROS arguments raise a one-line ``ValueError``; rcl's own error log lines printed during
    the parse are swallowed (they repeat the message with source locations).
    """
    import rclpy

    args = [PROGRAM]
    if ros_args:
        args += ["--ros-args", *ros_args]
    with _quiet_stderr() as captured:
        try:
            rclpy.init(args=args, context=context, domain_id=domain_id)
        except Exception as exc:
            captured.discard = True
            raise ValueError(f"--ros-args: {_rcl_message(exc)}") from None


def _rcl_message(exc: Exception) -> str:
    text = str(exc)
    if type(exc).__name__ == "UnknownROSArgsError":
        names = re.findall(r"'([^']*)'", text)
        return "unknown ROS argument(s) " + " ".join(names or [text])
    text = text.replace("failed to initialize rcl: ", "")
    text = re.split(r", at [/\\]", text)[0]
    return " ".join(text.split())


class _Captured:
    discard = False


class _quiet_stderr:
    """Redirect file descriptor 2 to a temporary file; replay it afterwards unless discarded."""

    def __enter__(self) -> _Captured:
        self.state = _Captured()
        sys.stderr.flush()
        self.tmp = tempfile.TemporaryFile()
        self.saved = os.dup(2)
        os.dup2(self.tmp.fileno(), 2)
        return self.state

    def __exit__(self, *exc: object) -> None:
        sys.stderr.flush()
        os.dup2(self.saved, 2)
        os.close(self.saved)
        if not self.state.discard:
            self.tmp.seek(0)
            data = self.tmp.read()
            if data:
                os.write(2, data)
        self.tmp.close()


# --- parameters from dataclasses ----------------------------------------------------------------
_SCALARS = (bool, int, float, str)
_ROS_TYPE_NAMES = {bool: "a boolean", int: "an integer", float: "a number", str: "a string"}


def field_docs(cls: type) -> dict[str, str]:
    """The docstring under each field of a dataclass (first paragraph, one line)."""
    return dict(_field_docs(cls))


@functools.cache
def _field_docs(cls: type) -> tuple[tuple[str, str], ...]:
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError, SyntaxError):
        return ()
    body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
    out = []
    for node, nxt in zip(body, body[1:]):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(nxt, ast.Expr)
            and isinstance(nxt.value, ast.Constant)
            and isinstance(nxt.value.value, str)
        ):
            first = nxt.value.value.strip().split("\n\n")[0]
            out.append((node.target.id, " ".join(first.split())))
    return tuple(out)


def scalar_type(hint: Any) -> tuple[type | None, bool]:
    """(bool/int/float/str, optional?) of a field's type hint; (None, _) for other types."""
    optional = False
    if isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union:
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        optional = len(args) < len(typing.get_args(hint))
        if len(args) != 1:
            return None, optional
        hint = args[0]
    return (hint if hint in _SCALARS else None), optional


def parameter_fields(cls: type, exclude: Iterable[str] = ()) -> list[str]:
    """Names of the fields of dataclass ``cls`` that can be ROS parameters (scalar types)."""
    hints = typing.get_type_hints(cls)
    skip = set(exclude)
    return [
        f.name
        for f in dataclasses.fields(cls)
        if f.name not in skip and not f.name.startswith("_") and scalar_type(hints[f.name])[0]
    ]


def coerce(name: str, value: Any, kind: type, optional: bool) -> Any:
    """A parameter's value as the field's type, or a one-line ``ValueError`` naming it."""
    if value is None:
        if optional:
            return None
        raise ValueError(f"parameter {name}: needs {_ROS_TYPE_NAMES[kind]} value")
    if kind is str and optional and value == "":
        return None
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if kind is bool and isinstance(value, bool):
        return value
    if kind is not bool and isinstance(value, kind) and not isinstance(value, bool):
        return value
    raise ValueError(f"parameter {name}: expected {_ROS_TYPE_NAMES[kind]}, got {value!r}")


def declare_config(
    node: Any, config: Any, names: Iterable[str] | None = None, prefix: str = ""
) -> Any:
    """Declare ``prefix + field`` for each named field of dataclass ``config`` (all scalar fields
    when ``names`` is None) and return ``config`` with the values the node resolved.

    The dataclass's value is the default; overrides from ``-p`` or ``--params-file`` win. A
    ``str | None`` field is the empty string when None. Values keep their type (an integer is
    taken for a float field); anything else is a one-line ``ValueError``. Validation of the
    dataclass itself (``__post_init__``) runs on the result.
    """
    from rcl_interfaces.msg import ParameterDescriptor

    cls = type(config)
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    wanted = parameter_fields(cls) if names is None else list(names)
    changes = {}
    for name in wanted:
        kind, optional = scalar_type(hints[name])
        if kind is None:
            raise TypeError(f"{cls.__name__}.{name} is not a scalar field")
        default = getattr(config, name)
        if default is None and kind is str:
            default = ""
        descriptor = ParameterDescriptor(description=docs.get(name, ""), dynamic_typing=True)
        value = node.declare_parameter(prefix + name, default, descriptor).value
        value = coerce(prefix + name, value, kind, optional)
        if value != getattr(config, name):
            changes[name] = value
    return dataclasses.replace(config, **changes) if changes else config


def overridden(node: Any, name: str) -> bool:
    """Whether ``-p`` or a params file set ``name`` for this node (before any declaration)."""
    return name in getattr(node, "_parameter_overrides", {})


__all__ = [
    "coerce",
    "declare_config",
    "field_docs",
    "init_context",
    "overridden",
    "parameter_fields",
    "scalar_type",
]
