"""ROS 2 Jazzy adapters: the robot driver (``driver.Ros2Robot``) and the simulator bridge.

This is the only package that imports rclpy. Importing it keeps DDS on this host unless the user
chose otherwise: ``ROS_AUTOMATIC_DISCOVERY_RANGE`` defaults to ``LOCALHOST`` (set it to ``SUBNET``
to split the executive and the robot across machines; see README "ROS 2").
"""

from __future__ import annotations

import os

DISCOVERY_ENV = "ROS_AUTOMATIC_DISCOVERY_RANGE"


def keep_dds_local() -> None:
    """Default DDS discovery to this host; a value the user already exported wins.

    Must run before ``rclpy.init`` (the middleware reads it when a context is created).
    """
    os.environ.setdefault(DISCOVERY_ENV, "LOCALHOST")


def check_domain_id(domain_id: int | None) -> int | None:
    """``domain_id`` if it is a valid ROS domain id (0..232), else a one-line ``ValueError``."""
    if domain_id is not None and not 0 <= int(domain_id) <= 232:
        raise ValueError(f"ROS domain id {domain_id} outside 0..232")
    return None if domain_id is None else int(domain_id)


keep_dds_local()
