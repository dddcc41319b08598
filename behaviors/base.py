"""Base class of the mission's leaf behaviours: ports (py_trees ``PortsMixin``) plus the shared
``WorldModel``. Leaves never block in ``update()``; they call a module and return a status."""

from __future__ import annotations

from typing import Any

from py_trees.common import Status
from py_trees.ports import BehaviourWithPorts, PortInformation

from behaviors.world_model import WorldModel, current

__all__ = ["MissionBehaviour", "port", "Status"]


def port(data_type: Any, default: Any = None, description: str = "") -> PortInformation:
    """A port declaration; a port with a default is optional in the tree file."""
    return PortInformation(
        data_type=data_type,
        required=default is None,
        description=description,
        default_value=default,
    )


class MissionBehaviour(BehaviourWithPorts):
    """A leaf of the mission tree. Subclasses declare ``INPUT_PORTS`` / ``OUTPUT_PORTS``."""

    def __init__(self, name: str = "", **kwargs: Any) -> None:
        super().__init__(name=name or type(self).__name__, **kwargs)

    @property
    def wm(self) -> WorldModel:
        return current()

    def inp(self, port_name: str) -> Any:
        """Value of an input port (its declared default when the tree leaves it out)."""
        return self.get_input(port_name)

    def out(self, port_name: str, value: Any) -> None:
        self._set_output(port_name, value)

    def stop_robot(self) -> None:
        try:
            self.wm.robot.stop()
        except RuntimeError:
            pass  # no world model (never set up): nothing to stop
