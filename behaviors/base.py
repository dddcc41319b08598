"""Base class of the mission's leaf behaviours: ports (py_trees ``PortsMixin``) plus the shared
``WorldModel``. Leaves never block in ``update()``; they call a module and return a status."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from py_trees.common import Status
from py_trees.ports import BehaviourWithPorts, PortInformation

from behaviors.world_model import WorldModel, current

__all__ = ["MissionBehaviour", "RangedPort", "port", "range_problem", "Status"]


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


class MissionBehaviour(BehaviourWithPorts):
    """A leaf of the mission tree. Subclasses declare ``INPUT_PORTS`` / ``OUTPUT_PORTS``."""

    def __init__(self, name: str = "", **kwargs: Any) -> None:
        super().__init__(name=name or type(self).__name__, **kwargs)

    @property
    def wm(self) -> WorldModel:
        return current()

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
        try:
            self.wm.robot.stop()
        except RuntimeError:
            pass  # no world model (never set up): nothing to stop
