"""Live view of a mission with rerun: camera, map, plan, robot, tree, captures (issue 10).

The runner talks to one object, ``MissionViz.create(mode, rrd_path)``:

* ``"off"`` returns the base class, whose methods do nothing (no rerun import, no cost);
* ``"rrd"`` writes a recording that ``rerun FILE`` opens later;
* ``"serve"`` starts rerun's gRPC server and its web viewer and prints the address, so a viewer
  can watch a headless robot from another machine.

Everything is logged on the ``sim_time`` timeline (the robot's clock, seconds). Images and the map
are throttled on that clock (``VizParams``) so that logging stays a small share of a tick. Entity
paths (the test and the replay rely on them):

``camera/rgb`` + ``camera/labels`` (overlay), ``depth``, ``map/points``, ``map/columns``,
``map/goals``, ``map/robot`` (transform) with ``map/robot/body`` and ``map/robot/camera`` (frustum), ``map/trail``, ``map/path``,
``map/dwa``, ``map/captures``, ``map/truth/...`` (ground truth, sim only: hide that one entity),
``tree`` (unicode text), ``tree_status/<node>`` (state timeline), ``nav/v``, ``nav/w``,
``captures/image``, ``captures/log``.
"""

from __future__ import annotations

import importlib
import math
import socket
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from core.labels import LABEL_COLORS, LABEL_NAMES
from executive.viz.world import world_truth_boxes
from robots.port import Pose2D

RERUN_BACKEND = "executive.viz.rerun"
"""Module of the rerun live view (``RerunViz``), loaded when a live mode is asked for."""

TIMELINE = "sim_time"
"""Name of the timeline every entity is logged on (robot clock, seconds)."""

STATUS_COLORS = {
    "INVALID": (128, 128, 128),
    "RUNNING": (60, 120, 230),
    "SUCCESS": (40, 180, 70),
    "FAILURE": (220, 40, 40),
}
"""Colour per py_trees status in the state timeline."""

ENTITY_PATHS = (
    "camera/rgb",
    "camera/labels",
    "depth",
    "map/points",
    "map/columns",
    "map/goals",
    "map/robot",
    "map/trail",
    "map/path",
    "map/dwa",
    "map/captures",
    "tree",
    "nav/v",
    "nav/w",
    "captures/image",
    "captures/log",
)
"""Entity paths a full mission logs (``map/truth/*`` and ``tree_status/*`` come on top)."""


@dataclass(frozen=True)
class VizParams:
    """How much the live view logs; periods are on the robot clock."""

    image_period_s: float = 0.5
    """Minimum time between two logged camera frames (RGB, labels, depth)."""
    image_scale: float = 0.5
    """Logged camera images are resized by this factor (1.0 = full resolution)."""
    jpeg_quality: int | None = 85
    """Camera RGB is stored as JPEG of this quality (None: raw pixels, 10x larger)."""
    map_period_s: float = 1.0
    """Minimum time between two logged map-point clouds (boxes and goals log on every call)."""
    max_map_points: int = 20000
    """Map clouds larger than this are subsampled (evenly) before logging."""
    trail_step_m: float = 0.02
    """A pose joins the trail once it is this far from the last trail point."""
    trail_period_s: float = 1.0
    """Minimum time between two re-logs of the whole trail."""
    dwa_horizon_s: float = 1.5
    """The DWA choice is drawn as the arc (v, w) sweeps in this time."""
    grpc_port: int | None = None
    """Port of rerun's gRPC server in ``serve`` mode (None: rerun's default, 9876)."""
    web_port: int | None = None
    """Port of the web viewer in ``serve`` mode (None: rerun's default, 9090)."""


def pose_matrix(pose: Pose2D | Sequence[float] | np.ndarray) -> np.ndarray:
    """A planar pose ([x, y, yaw] or Pose2D) or a (4, 4) / (3, 3) transform to a (4, 4) matrix."""
    if isinstance(pose, Pose2D):
        return pose.T()
    arr = np.asarray(pose, dtype=np.float64)
    if arr.shape == (4, 4):
        return arr
    if arr.shape == (3, 3):  # SE(2) homogeneous
        T = np.eye(4)
        T[:2, :2], T[:2, 3] = arr[:2, :2], arr[:2, 2]
        return T
    if arr.shape == (3,):
        return Pose2D(float(arr[0]), float(arr[1]), float(arr[2])).T()
    raise ValueError(f"map_to_world: expected [x, y, yaw] or a 4x4 matrix, got shape {arr.shape}")


def tree_snapshot(root: Any) -> tuple[str, dict[str, str]]:
    """py_trees' unicode rendering of ``root`` with statuses, and the status of the root and its
    children (the top-level nodes the state timeline shows)."""
    import py_trees

    text = py_trees.display.unicode_tree(root, show_status=True)
    statuses = {root.name: root.status.name}
    for child in getattr(root, "children", []):
        statuses[child.name] = child.status.name
    return text, statuses


class MissionViz:
    """The live view the runner logs into. This base class is mode ``off``: every call is a no-op."""

    mode = "off"
    address: str | None = None
    """Web-viewer address in ``serve`` mode."""

    @staticmethod
    def create(
        mode: str = "off",
        rrd_path: str | Path | None = None,
        *,
        tree_display: bool = False,
        params: VizParams | None = None,
        stream: TextIO | None = None,
    ) -> MissionViz:
        """The live view for ``mode`` (``off``, ``serve`` or ``rrd``).

        ``tree_display`` additionally prints py_trees' unicode tree to ``stream`` (stdout) each
        time it changes; it works with every mode.
        """
        if mode not in ("off", "serve", "rrd"):
            raise ValueError(f"viz mode {mode!r}: expected off, serve or rrd")
        if mode == "rrd" and rrd_path is None:
            raise ValueError("viz mode rrd needs an rrd_path")
        if mode == "off":
            return TreeDisplay(stream) if tree_display else MissionViz()
        # the rerun backend is a plug-in of this base class (it subclasses MissionViz), so the
        # base names it by path instead of importing it: no import cycle, and no rerun import
        # for missions that run without a live view
        backend = importlib.import_module(RERUN_BACKEND)
        return backend.RerunViz(
            mode,
            rrd_path,
            params or VizParams(),
            tree_display=TreeDisplay(stream) if tree_display else None,
        )

    def log_frame(self, t: float, frame: Any, labels: np.ndarray | None = None) -> None:
        """Camera RGB (``frame.rgb``), depth (``frame.depth_m``) and the label image."""

    def log_pose(self, t: float, pose_map: Pose2D) -> None:
        """The robot's pose in the map frame; also extends the trail."""

    def log_map(
        self,
        t: float,
        points_xyz: np.ndarray | None,
        point_labels: np.ndarray | None,
        columns: Sequence[Any],
        goals: Sequence[Any],
    ) -> None:
        """Map points (N, 3) with labels (N,), column boxes (``ColumnEntry``) and ``FaceGoal``s."""

    def log_nav(self, t: float, path: np.ndarray | None, v: float, w: float) -> None:
        """The global path (M, 2) in the map frame and the DWA command (v m/s, w rad/s)."""

    def log_tree(self, t: float, unicode_text: str, statuses: Mapping[str, str]) -> None:
        """The tree's unicode rendering (logged on change) and top-level node statuses."""

    def log_capture(self, t: float, rgb: np.ndarray, meta: Mapping[str, Any]) -> None:
        """A collected image and its captures.jsonl record."""

    def set_cameras(self, T_base_cam: np.ndarray, capture_intrinsics: Any = None) -> None:
        """The robot's cameras: the perception camera's mount (``Robot.T_base_cam``: the
        frustum on the robot) and the intrinsics of the inspection images (``Robot.
        capture_intrinsics``: each capture's frustum where it was taken)."""

    def log_world_truth(self, world: Any, map_to_world: Any) -> None:
        """The world's true geometry (sim only), placed in the map frame via ``map_to_world``."""

    def close(self) -> None:
        """Flush and close the recording or server; safe to call more than once."""

    def __enter__(self) -> MissionViz:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class TreeDisplay(MissionViz):
    """``--tree-display`` without rerun: prints the unicode tree whenever its text changes."""

    def __init__(self, stream: TextIO | None = None) -> None:
        self._stream = stream
        self._last: str | None = None

    def log_tree(self, t: float, unicode_text: str, statuses: Mapping[str, str]) -> None:
        if unicode_text == self._last:
            return
        self._last = unicode_text
        out = self._stream or sys.stdout
        out.write(f"--- t = {t:.2f} s ---\n{unicode_text}\n")
        out.flush()


def label_annotation() -> list[tuple[int, str, tuple[int, int, int]]]:
    """(id, name, colour) per Tokaido label, for rerun's AnnotationContext."""
    return [
        (i, name, (int(c[0]), int(c[1]), int(c[2])))
        for i, (name, c) in enumerate(zip(LABEL_NAMES, LABEL_COLORS))
    ]


def dwa_arc(pose: Pose2D, v: float, w: float, horizon_s: float, n: int = 12) -> np.ndarray:
    """(n, 2) points the unicycle command (v, w) sweeps from ``pose`` over ``horizon_s``."""
    ts = np.linspace(0.0, horizon_s, n)
    if abs(w) < 1e-6:
        x = pose.x + v * ts * math.cos(pose.yaw)
        y = pose.y + v * ts * math.sin(pose.yaw)
    else:
        yaw = pose.yaw + w * ts
        x = pose.x + v / w * (np.sin(yaw) - math.sin(pose.yaw))
        y = pose.y - v / w * (np.cos(yaw) - math.cos(pose.yaw))
    return np.stack([np.broadcast_to(x, ts.shape), np.broadcast_to(y, ts.shape)], axis=1)


def viewer_address(grpc_uri: str, web_port: int | None) -> str:
    """The web-viewer URL to print, with this host's name so another machine can reach it."""
    host = socket.gethostname()
    uri = grpc_uri.replace("127.0.0.1", host).replace("localhost", host)
    return f"http://{host}:{web_port or 9090}/?url={uri}"


__all__ = [
    "ENTITY_PATHS",
    "TIMELINE",
    "MissionViz",
    "TreeDisplay",
    "VizParams",
    "dwa_arc",
    "pose_matrix",
    "tree_snapshot",
    "world_truth_boxes",
]
