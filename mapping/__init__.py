"""Column mapping: label votes on SLAM map points, OPTICS instances, oriented boxes, the
parametric column map and its face goals. Pure: arrays and dataclasses in and out.

``ColumnMapper`` is the facade the mission uses; ``mapping.grid`` (navigation's) builds the
occupancy grid from the same map points and boxes.
"""

from mapping.boxes import Box, BoxParams, fit_box
from mapping.goals import FaceGoal, face_goals
from mapping.instances import InstanceParams, cluster_points
from mapping.mapper import ColumnMapper, MappingParams
from mapping.parametric_map import ColumnEntry, MapParams, ParametricMap
from mapping.votes import LabelVotes, VoteParams

__all__ = [
    "Box",
    "BoxParams",
    "ColumnEntry",
    "ColumnMapper",
    "FaceGoal",
    "InstanceParams",
    "LabelVotes",
    "MapParams",
    "MappingParams",
    "ParametricMap",
    "VoteParams",
    "cluster_points",
    "face_goals",
    "fit_box",
]
