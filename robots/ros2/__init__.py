"""ROS 2 Jazzy adapters: the robot driver (``driver.Ros2Robot``) and the simulator bridge.

This is the only package that imports rclpy. Importing it keeps DDS on this host unless the user
chose otherwise: ``ROS_AUTOMATIC_DISCOVERY_RANGE`` defaults to ``LOCALHOST`` (set it to ``SUBNET``
to split the executive and the robot across machines; see docs/ros2.md). It also lets the pip
wheels in this venv and a sourced system Jazzy live together (``prefer_matching_ros``).
"""

from __future__ import annotations

import os
import re
import sys

DISCOVERY_ENV = "ROS_AUTOMATIC_DISCOVERY_RANGE"
_PY_DIR = re.compile(r"[/\\]python(3\.\d+)[/\\](site|dist)-packages")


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


def _ros_prefixes() -> list[str]:
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    return [os.path.normpath(p) for p in prefixes] + ["/opt/ros"]


def prefer_matching_ros() -> list[str]:
    """Make a sourced system ROS and this interpreter's rclpy agree; returns the dropped paths.

    ``source /opt/ros/jazzy/setup.bash`` puts the system's ``python3.12/site-packages`` on
    ``PYTHONPATH``; in an interpreter of another version (this venv is 3.11) those compiled
    modules cannot load and would shadow the venv's wheels. Such entries under a ROS prefix are
    removed from ``sys.path``. With the wheels installed in this environment, its own prefix is
    put first on ``AMENT_PREFIX_PATH`` so the middleware plugin comes from the same build as
    rclpy. A system ROS of the interpreter's own version is left alone.
    """
    ours = f"{sys.version_info.major}.{sys.version_info.minor}"
    prefixes = _ros_prefixes()
    dropped = []
    for entry in list(sys.path):
        m = _PY_DIR.search(entry)
        norm = os.path.normpath(entry)
        if m and m.group(1) != ours and any(norm.startswith(p + os.sep) for p in prefixes):
            sys.path.remove(entry)
            dropped.append(entry)
    own_index = os.path.join(sys.prefix, "share", "ament_index")
    ament = os.environ.get("AMENT_PREFIX_PATH")
    if ament and os.path.isdir(own_index) and sys.prefix not in ament.split(os.pathsep):
        os.environ["AMENT_PREFIX_PATH"] = os.pathsep.join([sys.prefix, ament])
    return dropped


keep_dds_local()
prefer_matching_ros()
