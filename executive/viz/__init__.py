"""The live view: the no-op base the runner always talks to (``MissionViz``), the rerun backend
(``executive.viz.rerun``) and the simulator's ground truth drawn beside the map
(``executive.viz.world``). See docs/viz.md."""

from executive.viz.base import (
    ENTITY_PATHS,
    STATUS_COLORS,
    TIMELINE,
    MissionViz,
    TreeDisplay,
    VizParams,
    dwa_arc,
    label_annotation,
    pose_matrix,
    tree_snapshot,
    viewer_address,
)
from executive.viz.world import world_truth_boxes

__all__ = [
    "ENTITY_PATHS",
    "STATUS_COLORS",
    "TIMELINE",
    "MissionViz",
    "TreeDisplay",
    "VizParams",
    "dwa_arc",
    "label_annotation",
    "pose_matrix",
    "tree_snapshot",
    "viewer_address",
    "world_truth_boxes",
]
