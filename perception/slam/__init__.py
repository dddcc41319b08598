"""RGB-D visual SLAM with persistent map-point ids (ORB features, local map tracking, gtsam BA)."""

from perception.slam.tracker import Slam
from perception.slam.types import SlamParams, TrackingState, TrackResult

__all__ = ["Slam", "SlamParams", "TrackResult", "TrackingState"]
