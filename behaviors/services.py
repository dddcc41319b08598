"""What the tree calls: the mission's services, handed to every leaf at ``setup(services=...)``
(as py_trees_ros hands ``node=``), and the interfaces of the two the executive provides (the
capture sink and the live view).

Services do not change during a run (the frozen ``MissionServices``); what does change is a
belief on the blackboard (``behaviors.beliefs``). Each service is typed by a Protocol next to the
code it describes — ``perception.slam.api``, ``perception.segmentation.segmenter.FrameSegmenter``,
``mapping.api``, ``navigation.api``, ``robots.port.Robot`` — so the real classes and the test
kit's fakes are checked against the same interface by mypy.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from behaviors.world_model import MissionParams
from core.geometry import Pose2D
from mapping.api import ColumnMap, Costmap, DenseMap
from navigation.api import GoalNavigator, RecoveryFactory
from perception.segmentation.segmenter import FrameSegmenter
from perception.slam.api import SlamSystem
from robots.port import Robot

if TYPE_CHECKING:
    from behaviors.beliefs import Target
    from behaviors.world_model import MissionQueries

__all__ = ["CaptureSink", "FrameHook", "LiveView", "MissionServices"]


class CaptureSink(Protocol):
    """Stores one accepted image (the executive's capture store): ``frame`` has ``rgb`` (and
    ``t``, ``intrinsics``), ``meta`` is the record's fields; returns the stored record."""

    def __call__(
        self, target: Target, frame: Any, labels: np.ndarray | None, meta: dict[str, Any]
    ) -> Any: ...


class LiveView(Protocol):
    """The calls the leaves make on the live view (``executive.viz.MissionViz``). A view must
    never stop a mission: callers catch what it raises."""

    def log_frame(self, t: float, frame: Any, labels: np.ndarray | None = None) -> None: ...

    def log_pose(self, t: float, pose_map: Pose2D) -> None: ...

    def log_nav(self, t: float, path: np.ndarray | None, v: float, w: float) -> None: ...

    def log_capture(self, t: float, rgb: np.ndarray, meta: Mapping[str, Any]) -> None: ...


FrameHook = Callable[["MissionQueries"], None]
"""Called after each processed frame with the mission as Perceive sees it (the runner records
evaluation data there: segmentation confusion, ground-truth poses)."""


@dataclass(frozen=True)
class MissionServices:
    """The connections of one mission. None marks what a mission can do without: no
    ``costmap`` keeps the grid as it is (scripted tests), no ``capture_sink`` stores nothing, no
    ``viz`` logs nothing, no ``dense`` uses the SLAM points alone."""

    robot: Robot
    slam: SlamSystem
    segmenter: FrameSegmenter
    mapper: ColumnMap
    navigator: GoalNavigator
    params: MissionParams = field(default_factory=MissionParams)
    costmap: Costmap | None = None
    recovery_factory: RecoveryFactory | None = None
    capture_sink: CaptureSink | None = None
    viz: LiveView | None = None
    dense: DenseMap | None = None
    on_frame: FrameHook | None = None

    def now(self) -> float:
        """Mission time (s): the robot's clock."""
        return float(self.robot.now())

    def replace(self, **changes: Any) -> MissionServices:
        """A copy with ``changes`` (the runner adds the sink and the view once they exist)."""
        return dataclasses.replace(self, **changes)
