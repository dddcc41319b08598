"""YAML nodes with their line numbers, for validation errors of the form ``file:line: key: reason``."""

from __future__ import annotations

import math

import yaml


class WorldError(ValueError):
    """An invalid world file; the message is ``file:line: key: reason``."""


class AliasRefused(yaml.YAMLError):
    """A world file uses an anchor (``&name``) or an alias (``*name``)."""

    def __init__(self, event: yaml.Event) -> None:
        self.line = event.start_mark.line + 1 if event.start_mark is not None else 1
        name = str(getattr(event, "anchor", "") or "")
        self.name = name if len(name) <= 40 else name[:37] + "..."
        sign = "*" if isinstance(event, yaml.AliasEvent) else "&"
        super().__init__(f"{sign}{self.name}")


class NoAliasLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses anchors and aliases as it composes, before any alias is
    looked up: a world file is small enough to write out, and aliases nested a few levels deep
    make a few hundred bytes stand for gigabytes once anything (a check, an error message)
    walks or prints the document."""

    def compose_node(self, parent: yaml.Node | None, index: int) -> yaml.Node | None:
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None) is not None:
            raise AliasRefused(event)
        return super().compose_node(parent, index)


class _Ctx:
    """A YAML node plus where it came from, for error messages."""

    def __init__(self, node: yaml.Node, file: str, key: str) -> None:
        self.node, self.file, self.key = node, file, key

    @property
    def line(self) -> int:
        return self.node.start_mark.line + 1

    def error(self, reason: str) -> WorldError:
        return WorldError(f"{self.file}:{self.line}: {self.key or '<top>'}: {reason}")


def _kind(node: yaml.Node) -> str:
    if isinstance(node, yaml.MappingNode):
        return "a mapping"
    if isinstance(node, yaml.SequenceNode):
        return "a list"
    tag = node.tag.rsplit(":", 1)[-1]
    return {"str": "a string", "int": "an integer", "float": "a number", "bool": "a boolean"}.get(
        tag, tag
    )


class _Map:
    """A YAML mapping whose keys are checked against the allowed set."""

    def __init__(self, ctx: _Ctx, allowed: tuple[str, ...]) -> None:
        if not isinstance(ctx.node, yaml.MappingNode):
            raise ctx.error(f"expected a mapping, got {_kind(ctx.node)}")
        self.ctx = ctx
        self.items: dict[str, yaml.Node] = {}
        for knode, vnode in ctx.node.value:
            key = str(knode.value)
            path = f"{ctx.key}.{key}" if ctx.key else key
            if key not in allowed:
                raise WorldError(
                    f"{ctx.file}:{knode.start_mark.line + 1}: {path}: unknown key "
                    f"(expected one of {', '.join(allowed)})"
                )
            if key in self.items:
                raise WorldError(f"{ctx.file}:{knode.start_mark.line + 1}: {path}: duplicate key")
            self.items[key] = vnode

    def sub(self, key: str) -> _Ctx:
        path = f"{self.ctx.key}.{key}" if self.ctx.key else key
        return _Ctx(self.items[key], self.ctx.file, path)

    def has(self, key: str) -> bool:
        return key in self.items

    def missing(self, key: str) -> WorldError:
        path = f"{self.ctx.key}.{key}" if self.ctx.key else key
        return WorldError(f"{self.ctx.file}:{self.ctx.line}: {path}: required key is missing")

    def number(
        self, key: str, default: float | None = None, *, positive: bool = False, minimum=None
    ) -> float:
        if key not in self.items:
            if default is None:
                raise self.missing(key)
            return float(default)
        c = self.sub(key)
        if not isinstance(c.node, yaml.ScalarNode) or c.node.tag not in (
            "tag:yaml.org,2002:int",
            "tag:yaml.org,2002:float",
        ):
            raise c.error(f"expected a number, got {_kind(c.node)} {_show(c.node)}")
        value = float(yaml.safe_load(c.node.value))
        if not math.isfinite(value):
            raise c.error(f"expected a finite number, got {c.node.value}")
        if positive and value <= 0:
            raise c.error(f"must be > 0, got {c.node.value}")
        if minimum is not None and value < minimum:
            raise c.error(f"must be >= {minimum}, got {c.node.value}")
        return value

    def integer(self, key: str, default: int) -> int:
        if key not in self.items:
            return default
        c = self.sub(key)
        if not isinstance(c.node, yaml.ScalarNode) or c.node.tag != "tag:yaml.org,2002:int":
            raise c.error(f"expected an integer, got {_kind(c.node)} {_show(c.node)}")
        return int(yaml.safe_load(c.node.value))

    def boolean(self, key: str, default: bool) -> bool:
        if key not in self.items:
            return default
        c = self.sub(key)
        if not isinstance(c.node, yaml.ScalarNode) or c.node.tag != "tag:yaml.org,2002:bool":
            raise c.error(f"expected true or false, got {_kind(c.node)} {_show(c.node)}")
        return bool(yaml.safe_load(c.node.value))

    def string(self, key: str, default: str | None = None) -> str:
        if key not in self.items:
            if default is None:
                raise self.missing(key)
            return default
        c = self.sub(key)
        if not isinstance(c.node, yaml.ScalarNode) or c.node.tag not in (
            "tag:yaml.org,2002:str",
            "tag:yaml.org,2002:int",
        ):
            raise c.error(f"expected a string, got {_kind(c.node)} {_show(c.node)}")
        return str(c.node.value)

    def seq(self, key: str) -> list[_Ctx]:
        if key not in self.items:
            return []
        c = self.sub(key)
        if isinstance(c.node, yaml.ScalarNode) and c.node.tag == "tag:yaml.org,2002:null":
            return []
        if not isinstance(c.node, yaml.SequenceNode):
            raise c.error(f"expected a list, got {_kind(c.node)}")
        return [_Ctx(n, c.file, f"{c.key}[{i}]") for i, n in enumerate(c.node.value)]


def _show(node: yaml.Node) -> str:
    return repr(node.value) if isinstance(node, yaml.ScalarNode) else ""
