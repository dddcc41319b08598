"""BT.CPP v4 scripting on py_trees: the ``Script`` / ``ScriptCondition`` nodes, the
pre/post-condition attributes (``Conditioned``, mixed into a node class by the loader), the
blackboard as scripts see it, and the SKIPPED helpers the control nodes share.

SKIPPED. BT.CPP v4 has a fifth status, SKIPPED (a ``_skipIf`` / ``_while`` pre-condition held
the node back); py_trees has not. Here a skipped node sets ``node.skipped = True`` and reports
the status its parent passes over: SUCCESS under a Sequence-like parent, FAILURE under a
Fallback-like one (a parent class with ``SKIP_AS_FAILURE``), so the parent goes on to the next
child as BT.CPP's does (``behaviors.control`` has the composites that count skips).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterator
from typing import Any, ClassVar

import py_trees
from py_trees.common import Status
from py_trees.ports import PortInformation, PortsMixin

from behaviors.base import port
from behaviors.script import Env, Program, ScriptError, parse, truthy

NO_PORTS: dict = {}

PRE_CONDITIONS = ("_failureIf", "_successIf", "_skipIf", "_while")
"""BT.CPP v4 pre-condition attributes, in the order BT.CPP checks them."""
POST_CONDITIONS = ("_onSuccess", "_onFailure", "_onHalted", "_post")
"""BT.CPP v4 post-condition attributes (scripts run when the node completes or is halted)."""


# --- SKIPPED --------------------------------------------------------------------------------------
def was_skipped(node: py_trees.behaviour.Behaviour) -> bool:
    """True when ``node``'s last tick was a skip (see the module docstring)."""
    return bool(getattr(node, "skipped", False))


def skip_status(node: py_trees.behaviour.Behaviour) -> Status:
    """The status a skipped ``node`` reports: the one its parent passes over (decorators on the
    way up are skipped too, so their parent decides)."""
    parent = node.parent
    while isinstance(parent, py_trees.decorators.Decorator):
        parent = parent.parent
    if parent is None:
        return Status.SUCCESS
    as_failure = getattr(
        parent, "SKIP_AS_FAILURE", isinstance(parent, py_trees.composites.Selector)
    )
    return Status.FAILURE if as_failure else Status.SUCCESS


# --- scripts on the blackboard --------------------------------------------------------------------
def _root_key(name: str) -> str:
    return "/" + name


class BlackboardEnv:
    """A script's view of the blackboard: ``resolve`` turns a variable name into the absolute key
    (the node's subtree namespace and remappings, set by the loader); ``@name`` is the root's."""

    def __init__(self, resolve: Callable[[str], str] = _root_key) -> None:
        self.resolve = resolve

    def key(self, name: str) -> str:
        return "/" + name[1:] if name.startswith("@") else self.resolve(name)

    def exists(self, name: str) -> bool:
        return self.key(name) in py_trees.blackboard.Blackboard.storage

    def get(self, name: str) -> Any:
        return py_trees.blackboard.Blackboard.storage[self.key(name)]

    def set(self, name: str, value: Any) -> None:
        py_trees.blackboard.Blackboard.set(self.key(name), value)


def _where(node: py_trees.behaviour.Behaviour) -> str:
    return f"<{type(node).__name__} name='{node.name.split('.')[-1]}'>"


class Conditioned:
    """BT.CPP v4 pre/post-conditions on any node (mixed in by ``with_conditions``).

    Pre-conditions are checked when the node is not RUNNING (BT.CPP: IDLE): ``_failureIf`` /
    ``_successIf`` true -> FAILURE / SUCCESS without ticking, ``_skipIf`` true or ``_while``
    false -> skipped. ``_while`` is checked on every tick: false while RUNNING halts the node
    (``_onHalted`` runs) and skips it. When the node completes, ``_onSuccess`` or ``_onFailure``
    runs, then ``_post``."""

    _conditions: dict[str, Program] = {}
    _cond_env: Env = BlackboardEnv()

    def bind_conditions(self, programs: dict[str, Program], env: Env) -> None:
        self._conditions = dict(programs)
        self._cond_env = env

    def _test(self, attr: str) -> bool:
        try:
            return self._conditions[attr].test(self._cond_env)
        except ScriptError as exc:
            raise ScriptError(f"{_where(self)} {attr}: {exc}") from None  # type: ignore[arg-type]

    def _run_post(self, status: Status) -> None:
        attrs = ("_onSuccess",) if status == Status.SUCCESS else ("_onFailure",)
        for attr in (*attrs, "_post"):
            prog = self._conditions.get(attr)
            if prog is not None:
                try:
                    prog.run(self._cond_env)
                except ScriptError as exc:
                    raise ScriptError(f"{_where(self)} {attr}: {exc}") from None  # type: ignore[arg-type]

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        me: Any = self
        if not self._conditions:
            yield from super().tick()  # type: ignore[misc]
            return
        forced: Status | str | None = None
        if me.status != Status.RUNNING:
            for attr in PRE_CONDITIONS:
                if attr not in self._conditions:
                    continue
                held = self._test(attr)
                if attr == "_while":
                    forced = None if held else "skip"
                elif held:
                    forced = {"_failureIf": Status.FAILURE, "_successIf": Status.SUCCESS}.get(
                        attr, "skip"
                    )
                if forced is not None:
                    break
        elif "_while" in self._conditions and not self._test("_while"):
            me.stop(Status.INVALID)  # halt: _onHalted runs
            forced = "skip"
        if forced == "skip":
            me.skipped = True
            me.status = skip_status(me)
            me.feedback_message = "skipped (pre-condition)"
            yield me
            return
        me.skipped = False
        if isinstance(forced, Status):
            me.status = forced
            me.feedback_message = f"{forced.value.lower()} by pre-condition"
            self._run_post(forced)
            yield me
            return
        for node in super().tick():  # type: ignore[misc]
            if node is me and me.status in (Status.SUCCESS, Status.FAILURE) and not was_skipped(me):
                self._run_post(me.status)
            yield node

    def stop(self, new_status: Status = Status.INVALID) -> None:
        me: Any = self
        prog = self._conditions.get("_onHalted")
        if prog is not None and new_status == Status.INVALID and me.status == Status.RUNNING:
            prog.run(self._cond_env)
        super().stop(new_status)  # type: ignore[misc]


@functools.cache
def with_conditions(cls: type) -> type:
    """``cls`` with pre/post-condition support (same name; ``isinstance`` still holds)."""
    ns = {"__module__": cls.__module__, "__qualname__": cls.__qualname__, "__doc__": cls.__doc__}
    return type(cls.__name__, (Conditioned, cls), ns, register=False)


# --- scripts --------------------------------------------------------------------------------------
class Script(PortsMixin, py_trees.behaviour.Behaviour):
    """BT.CPP Script: runs ``code`` (the script subset of ``behaviors.script``) on the blackboard
    and succeeds; a runtime error (unknown variable, type mismatch) raises ScriptError."""

    INPUT_PORTS = NO_PORTS
    OUTPUT_PORTS = NO_PORTS
    PARAMS: ClassVar[dict[str, PortInformation]] = {
        "code": port(str, None, "statements, e.g. count := count + 1; done := count >= 3")
    }

    def __init__(self, name: str = "", code: str = "", **kwargs: Any) -> None:
        super().__init__(name=name or type(self).__name__, **kwargs)
        self.program = parse(code)
        self.env: Env = BlackboardEnv()

    def bind_scope(self, resolve: Callable[[str], str]) -> None:
        """Resolve variable names like ``{key}`` ports of this node (namespace, remappings)."""
        self.env = BlackboardEnv(resolve)

    def run_script(self) -> Any:
        try:
            return self.program.run(self.env)
        except ScriptError as exc:
            raise ScriptError(f"{_where(self)} code: {exc}") from None

    def update(self) -> Status:
        self.run_script()
        return Status.SUCCESS


class ScriptCondition(Script):
    """BT.CPP ScriptCondition: SUCCESS when ``code`` (its last statement) is true, else FAILURE."""

    PARAMS: ClassVar[dict[str, PortInformation]] = {
        "code": port(str, None, "a condition, e.g. faces_done >= 4 && !aborted")
    }
    BT_CATEGORY = "Condition"

    def update(self) -> Status:
        try:
            held = truthy(self.run_script())
        except ScriptError as exc:  # not a condition (run_script names the node itself)
            if str(exc).startswith("<"):
                raise
            raise ScriptError(f"{_where(self)} code: {exc}") from None
        return Status.SUCCESS if held else Status.FAILURE
