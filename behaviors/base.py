"""Base class of the mission's leaf behaviours: ports (py_trees ``PortsMixin``), the mission's
services (handed at ``setup(services=...)``) and its beliefs (blackboard keys each leaf class
registers with READ or WRITE access in ``BELIEFS``). Leaves never block in ``update()``; they call
a module and return a status. A leaf that runs over several ticks builds on
``behaviors.action.ActionLeaf`` (start / step / cancel, its failure code on ``error_code``)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import py_trees
from py_trees.common import Access, Status
from py_trees.ports import BehaviourWithPorts, PortInformation

from behaviors.beliefs import (
    BELIEF_KEYS,
    CostmapBelief,
    FaceBelief,
    MissionLog,
    PerceptionBelief,
)
from behaviors.world_model import MissionQueries

if TYPE_CHECKING:
    from behaviors.services import MissionServices

__all__ = [
    "READ",
    "WRITE",
    "Access",
    "LeafWorld",
    "MissionBehaviour",
    "RangedPort",
    "Status",
    "port",
    "range_problem",
    "setup_tree",
]

READ, WRITE = Access.READ, Access.WRITE


@dataclass(frozen=True)
class RangedPort(PortInformation):
    """A port whose numbers must lie in a range (``ge`` / ``gt`` lower bound, ``le`` upper)."""

    ge: float | None = None
    gt: float | None = None
    le: float | None = None

    def range_text(self) -> str:
        """The range as people write it (``>= 0``, ``> 0, <= 1``), empty when unbounded."""
        parts = [f">= {self.ge:g}"] if self.ge is not None else []
        parts += [f"> {self.gt:g}"] if self.gt is not None else []
        parts += [f"<= {self.le:g}"] if self.le is not None else []
        return ", ".join(parts)


def port(
    data_type: Any,
    default: Any = None,
    description: str = "",
    *,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
) -> PortInformation:
    """A port declaration; a port with a default is optional in the tree file. ``ge``/``gt``/``le``
    bound a number port (the loader refuses constants outside, ``inp`` blackboard values)."""
    if ge is None and gt is None and le is None:
        return PortInformation(
            data_type=data_type,
            required=default is None,
            description=description,
            default_value=default,
        )
    return RangedPort(
        data_type=data_type,
        required=default is None,
        description=description,
        default_value=default,
        ge=ge,
        gt=gt,
        le=le,
    )


def range_problem(info: PortInformation, value: Any) -> str | None:
    """Why ``value`` does not fit a number port (non-finite, out of range), or None when it fits."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    if isinstance(value, float) and not math.isfinite(value):
        return "expected a finite number"
    if isinstance(info, RangedPort):
        low_ok = (info.ge is None or value >= info.ge) and (info.gt is None or value > info.gt)
        if not low_ok or (info.le is not None and value > info.le):
            return f"expected a number {info.range_text()}"
    return None


class LeafWorld(MissionQueries):
    """One leaf's view of the mission: the services it was set up with and the beliefs its
    blackboard client registered (each access goes through the client, so py_trees records it;
    a belief the leaf did not register raises AttributeError naming the leaf and the key)."""

    def __init__(self, services: MissionServices, client: py_trees.blackboard.Client) -> None:
        self._services = services
        self._client = client

    @property
    def services(self) -> MissionServices:
        return self._services

    @property
    def perception(self) -> PerceptionBelief:
        return self._client.get(BELIEF_KEYS["perception"])  # type: ignore[no-any-return]

    @property
    def costmap(self) -> CostmapBelief:
        return self._client.get(BELIEF_KEYS["costmap"])  # type: ignore[no-any-return]

    @property
    def faces(self) -> FaceBelief:
        return self._client.get(BELIEF_KEYS["faces"])  # type: ignore[no-any-return]

    @property
    def log(self) -> MissionLog:
        return self._client.get(BELIEF_KEYS["log"])  # type: ignore[no-any-return]


class MissionBehaviour(BehaviourWithPorts):
    """A leaf of the mission tree. Subclasses declare ``INPUT_PORTS`` / ``OUTPUT_PORTS`` and the
    beliefs they use, ``BELIEFS = {"faces": WRITE, "perception": READ}`` (names of
    ``behaviors.beliefs.BELIEF_KEYS``). ``setup(services=...)`` hands them the mission's services
    (the runner does it for the whole tree, ``setup_tree``; the test kit's ``build`` and
    ``tick_until`` too)."""

    BELIEFS: ClassVar[Mapping[str, Access]] = {}

    def __init__(self, name: str = "", **kwargs: Any) -> None:
        super().__init__(name=name or type(self).__name__, **kwargs)
        self.beliefs = self.attach_blackboard_client(name=self.name)
        for belief, access in self.BELIEFS.items():
            if belief not in BELIEF_KEYS:
                raise ValueError(
                    f"{type(self).__name__}.BELIEFS: unknown belief {belief!r} "
                    f"(one of {', '.join(BELIEF_KEYS)})"
                )
            self.beliefs.register_key(BELIEF_KEYS[belief], access=access)
        self._services: MissionServices | None = None
        self._world: LeafWorld | None = None

    def setup(self, **kwargs: Any) -> None:
        """Take the mission's services (``services=``); other arguments are ignored."""
        services = kwargs.get("services")
        if services is not None:
            self._services = services
            self._world = LeafWorld(services, self.beliefs)

    @property
    def services(self) -> MissionServices:
        if self._services is None:
            raise RuntimeError(
                f"<{type(self).__name__} name='{self.name}'> was not set up: call "
                "setup(services=...) on the tree first (behaviors.base.setup_tree)"
            )
        return self._services

    @property
    def world(self) -> LeafWorld:
        """Services and this leaf's registered beliefs, with the mission's queries."""
        if self._world is None:
            self.services  # noqa: B018  (raises the not-set-up error)
        assert self._world is not None
        return self._world

    def inp(self, port_name: str) -> Any:
        """Value of an input port (its declared default when the tree leaves it out); a number from
        the blackboard outside the port's range raises ValueError naming node and port."""
        value = self.get_input(port_name)
        problem = range_problem(self.input_ports()[port_name], value)
        if problem:
            raise ValueError(
                f"<{type(self).__name__} name='{self.name}'> port {port_name}: {problem}, got {value!r}"
            )
        return value

    def out(self, port_name: str, value: Any) -> None:
        self._set_output(port_name, value)

    def stop_robot(self) -> None:
        if self._services is not None:  # never set up: nothing to stop
            self._services.robot.stop()


def setup_tree(root: py_trees.behaviour.Behaviour, services: MissionServices) -> None:
    """Hand ``services`` to every node of the tree under ``root`` (``setup(services=...)``, as
    py_trees_ros hands ``node=``)."""
    for node in root.iterate():
        node.setup(services=services)
