"""The rerun-backed ``MissionViz`` (modes ``rrd`` and ``serve``); see ``executive.viz``."""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from core.labels import LABEL_COLORS, NUM_CLASSES
from executive.viz.base import (
    STATUS_COLORS,
    TIMELINE,
    MissionViz,
    TreeDisplay,
    VizParams,
    dwa_arc,
    label_annotation,
    pose_matrix,
    viewer_address,
)
from executive.viz.world import world_truth_boxes
from robots.port import Pose2D
from robots.spec import CameraMount

log = logging.getLogger(__name__)

ROBOT_HEIGHT_M = 0.2
GOAL_COLORS = {"done": (40, 200, 70), "pending": (250, 200, 0), "invalid": (220, 40, 40)}


def default_blueprint() -> rrb.Blueprint:
    """3-D map on the left; camera, depth, tree and timelines on the right."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin="map", name="map"),
                rrb.StateTimelineView(origin="tree_status", name="tree status"),
                row_shares=[4, 1],
            ),
            rrb.Vertical(
                rrb.Spatial2DView(origin="camera", name="camera + segmentation"),
                rrb.Spatial2DView(origin="depth", name="depth"),
                rrb.Spatial2DView(origin="captures", name="last capture"),
            ),
            rrb.Vertical(
                rrb.TextDocumentView(origin="tree", name="tree"),
                rrb.TimeSeriesView(origin="nav", name="DWA v, w"),
                row_shares=[3, 1],
            ),
            column_shares=[3, 2, 2],
        ),
        collapse_panels=True,
    )


def height_colors(z_m: np.ndarray, top_m: float = 4.0) -> np.ndarray:
    """(N, 3) uint8 colours from blue (floor) to yellow (``top_m``), for unlabelled points."""
    f = np.clip(np.asarray(z_m, dtype=np.float32) / top_m, 0.0, 1.0)[:, None]
    low, high = np.array([40, 80, 220], np.float32), np.array([250, 220, 40], np.float32)
    return (low + f * (high - low)).astype(np.uint8)


def _yaw_quaternion(yaw: float) -> list[float]:
    """xyzw quaternion of a rotation about z."""
    return [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]


class RerunViz(MissionViz):
    """Logs the mission into a rerun recording stream (file or gRPC server)."""

    def __init__(
        self,
        mode: str,
        rrd_path: str | Path | None,
        params: VizParams,
        tree_display: TreeDisplay | None = None,
    ) -> None:
        self.mode = mode
        self.params = params
        self._tree_display = tree_display
        self.rec = rr.RecordingStream("bridge-inspector")
        blueprint = default_blueprint()
        if mode == "rrd":
            assert rrd_path is not None
            Path(rrd_path).parent.mkdir(parents=True, exist_ok=True)
            self.rec.save(str(rrd_path), default_blueprint=blueprint)
        else:
            uri = self.rec.serve_relay(grpc_port=params.grpc_port, default_blueprint=blueprint)
            rr.serve_web_viewer(web_port=params.web_port, open_browser=False, connect_to=uri)
            self.address = viewer_address(uri, params.web_port)
            log.info("rerun viewer: %s  (native: rerun %s)", self.address, uri)
        self.rec.log("/", rr.AnnotationContext(label_annotation()), static=True)
        self.rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self.rec.log(
            "map/robot/body",
            rr.Boxes3D(
                centers=[[0.0, 0.0, ROBOT_HEIGHT_M / 2]],
                half_sizes=[[0.1, 0.1, ROBOT_HEIGHT_M / 2]],
                colors=[(80, 80, 80)],
            ),
            static=True,
        )
        self.rec.log(
            "tree_status",
            rr.StateConfiguration(
                values=list(STATUS_COLORS),
                colors=list(STATUS_COLORS.values()),
            ),
            static=True,
        )
        self._last_image_t = -math.inf
        self._last_map_t = -math.inf
        self._last_trail_t = -math.inf
        self._trail: list[tuple[float, float]] = []
        self._pose: Pose2D | None = None
        self._tree_text: str | None = None
        self._statuses: dict[str, str] = {}
        self._captures: list[tuple[float, float]] = []
        self._closed = False
        self._frustum_logged = False
        self.T_base_cam = CameraMount().T_base_cam()
        """Camera pose on the robot for the frustum (the TurtleBot3 mount until ``set_cameras``)."""
        self.capture_intrinsics: Any = None
        """Intrinsics of the inspection images (None: their frustums are not drawn)."""

    def set_cameras(self, T_base_cam: np.ndarray, capture_intrinsics: Any = None) -> None:
        self.T_base_cam = np.asarray(T_base_cam, dtype=float).copy()
        self.capture_intrinsics = capture_intrinsics
        if self._frustum_logged:  # already drawn at the old mount
            self._frustum_logged = False

    def _at(self, t: float) -> None:
        self.rec.set_time(TIMELINE, duration=float(t))

    # --- camera ---------------------------------------------------------------------------
    def log_frame(self, t: float, frame: Any, labels: np.ndarray | None = None) -> None:
        if t - self._last_image_t < self.params.image_period_s:
            return
        self._last_image_t = t
        if not self._frustum_logged:
            self._log_frustum(frame.intrinsics)
        self._at(t)
        s = self.params.image_scale
        rgb, depth = frame.rgb, frame.depth_m
        if s != 1.0:
            size = (max(1, round(rgb.shape[1] * s)), max(1, round(rgb.shape[0] * s)))
            rgb = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
            depth = cv2.resize(depth, size, interpolation=cv2.INTER_NEAREST)
            if labels is not None:
                labels = cv2.resize(labels, size, interpolation=cv2.INTER_NEAREST)
        image = rr.Image(np.ascontiguousarray(rgb))
        q = self.params.jpeg_quality
        self.rec.log("camera/rgb", image.compress(jpeg_quality=q) if q else image)
        if labels is not None:
            self.rec.log("camera/labels", rr.SegmentationImage(labels, opacity=0.5))
        depth_mm = np.clip(np.nan_to_num(depth) * 1000.0, 0, 65535).astype(np.uint16)
        self.rec.log("depth", rr.DepthImage(depth_mm, meter=1000.0))

    def _log_frustum(self, K: Any) -> None:
        """The camera's viewing frustum on the robot (static: the mount does not move)."""
        self._frustum_logged = True
        T = self.T_base_cam
        self.rec.log(
            "map/robot/camera",
            rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]),
            static=True,
        )
        self.rec.log("map/robot/camera", _pinhole(K), static=True)

    # --- robot ----------------------------------------------------------------------------
    def log_pose(self, t: float, pose_map: Pose2D) -> None:
        self._at(t)
        self._pose = pose_map
        self.rec.log(
            "map/robot",
            rr.Transform3D(
                translation=[pose_map.x, pose_map.y, 0.0],
                quaternion=rr.Quaternion(xyzw=_yaw_quaternion(pose_map.yaw)),
            ),
        )
        last = self._trail[-1] if self._trail else None
        if last is None or math.hypot(pose_map.x - last[0], pose_map.y - last[1]) >= (
            self.params.trail_step_m
        ):
            self._trail.append((pose_map.x, pose_map.y))
        if t - self._last_trail_t >= self.params.trail_period_s and len(self._trail) > 1:
            self._last_trail_t = t
            strip = np.column_stack([np.asarray(self._trail), np.full(len(self._trail), 0.01)])
            self.rec.log("map/trail", rr.LineStrips3D([strip], colors=[(90, 90, 255)]))

    # --- map ------------------------------------------------------------------------------
    def log_map(
        self,
        t: float,
        points_xyz: np.ndarray | None,
        point_labels: np.ndarray | None,
        columns: Sequence[Any],
        goals: Sequence[Any],
    ) -> None:
        self._at(t)
        if points_xyz is not None and t - self._last_map_t >= self.params.map_period_s:
            self._last_map_t = t
            xyz = np.asarray(points_xyz, dtype=np.float32).reshape(-1, 3)
            lab = None if point_labels is None else np.asarray(point_labels).reshape(-1)
            if len(xyz) > self.params.max_map_points:
                keep = np.linspace(0, len(xyz) - 1, self.params.max_map_points).astype(int)
                xyz = xyz[keep]
                lab = None if lab is None else lab[keep]
            colors = (
                height_colors(xyz[:, 2])
                if lab is None
                else LABEL_COLORS[np.clip(lab, 0, NUM_CLASSES - 1)]
            )
            self.rec.log("map/points", rr.Points3D(xyz, colors=colors, radii=0.015))
        self._log_columns(columns)
        self._log_goals(goals, columns)

    def _log_columns(self, columns: Sequence[Any]) -> None:
        if not columns:
            self.rec.log("map/columns", rr.Clear(recursive=False))
            return
        centers, halves, quats, labels = [], [], [], []
        for col in columns:
            box = col.box
            cx, cy = np.asarray(box.center_xy, dtype=float)
            sx, sy = np.asarray(box.size, dtype=float)
            z0, z1 = float(box.z_min), float(box.z_max)
            centers.append([cx, cy, (z0 + z1) / 2])
            halves.append([sx / 2, sy / 2, max(z1 - z0, 0.01) / 2])
            quats.append(_yaw_quaternion(float(box.yaw_rad)))
            done = "".join(str(f) for f in sorted(getattr(col, "faces_done", ()))) or "-"
            labels.append(f"C{col.id} done:{done}")
        self.rec.log(
            "map/columns",
            rr.Boxes3D(
                centers=centers,
                half_sizes=halves,
                quaternions=quats,
                labels=labels,
                colors=[(220, 20, 60)] * len(centers),
            ),
        )

    def _log_goals(self, goals: Sequence[Any], columns: Sequence[Any]) -> None:
        if not goals:
            self.rec.log("map/goals", rr.Clear(recursive=False))
            return
        done = {(col.id, f) for col in columns for f in getattr(col, "faces_done", frozenset())}
        origins, vectors, colors, labels = [], [], [], []
        for g in goals:
            origins.append([g.x, g.y, 0.05])
            vectors.append([0.3 * math.cos(g.yaw), 0.3 * math.sin(g.yaw), 0.0])
            key = (g.column_id, g.face)
            state = "done" if key in done else ("pending" if g.valid else "invalid")
            colors.append(GOAL_COLORS[state])
            labels.append(f"C{g.column_id}f{g.face}")
        self.rec.log(
            "map/goals", rr.Arrows3D(origins=origins, vectors=vectors, colors=colors, labels=labels)
        )

    # --- navigation -----------------------------------------------------------------------
    def log_nav(self, t: float, path: np.ndarray | None, v: float, w: float) -> None:
        self._at(t)
        if path is not None and len(path) > 1:
            p = np.asarray(path, dtype=np.float32).reshape(-1, 2)
            strip = np.column_stack([p, np.full(len(p), 0.02, dtype=np.float32)])
            self.rec.log("map/path", rr.LineStrips3D([strip], colors=[(0, 200, 200)]))
        else:
            self.rec.log("map/path", rr.Clear(recursive=False))
        if self._pose is not None:
            arc = dwa_arc(self._pose, v, w, self.params.dwa_horizon_s)
            arc3 = np.column_stack([arc, np.full(len(arc), 0.03)])
            self.rec.log("map/dwa", rr.LineStrips3D([arc3], colors=[(255, 120, 0)]))
        self.rec.log("nav/v", rr.Scalars(float(v)))
        self.rec.log("nav/w", rr.Scalars(float(w)))

    # --- tree -----------------------------------------------------------------------------
    def log_tree(self, t: float, unicode_text: str, statuses: Mapping[str, str]) -> None:
        if self._tree_display is not None:
            self._tree_display.log_tree(t, unicode_text, statuses)
        self._at(t)
        if unicode_text != self._tree_text:
            self._tree_text = unicode_text
            self.rec.log(
                "tree",
                rr.TextDocument(f"```\n{unicode_text}\n```", media_type=rr.MediaType.MARKDOWN),
            )
        for name, status in statuses.items():
            if self._statuses.get(name) != status:
                self._statuses[name] = status
                self.rec.log(f"tree_status/{_entity_name(name)}", rr.StateChange(state=status))

    # --- captures -------------------------------------------------------------------------
    def log_capture(self, t: float, rgb: np.ndarray, meta: Mapping[str, Any]) -> None:
        self._at(t)
        self.rec.log("captures/image", rr.Image(rgb))
        col, face = meta.get("column"), meta.get("face")
        self.rec.log("captures/log", rr.TextLog(f"C{col} face {face}: {meta.get('image', '')}"))
        pose = meta.get("pose")
        if pose is not None:
            self._captures.append((float(pose[0]), float(pose[1])))
            pts = np.column_stack([np.asarray(self._captures), np.full(len(self._captures), 0.05)])
            self.rec.log("map/captures", rr.Points3D(pts, colors=[(255, 0, 255)], radii=0.04))
        T = meta.get("T_map_cam")
        K = self.capture_intrinsics
        if T is not None and K is not None:
            # the inspection camera where it took the image (on a mast, at its tilt)
            T = np.asarray(T, dtype=float).reshape(4, 4)
            self.rec.log(
                "map/captures/camera",
                rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]),
                _pinhole(K),
            )

    # --- ground truth ---------------------------------------------------------------------
    def log_world_truth(self, world: Any, map_to_world: Any) -> None:
        T_world_map = pose_matrix(map_to_world)
        T_map_world = np.linalg.inv(T_world_map)
        self.rec.log(
            "map/truth",
            rr.Transform3D(translation=T_map_world[:3, 3], mat3x3=T_map_world[:3, :3]),
            static=True,
        )
        boxes = world_truth_boxes(world)
        if boxes:
            self.rec.log(
                "map/truth/solids",
                rr.Boxes3D(
                    centers=[b.center for b in boxes],
                    half_sizes=[b.half_size for b in boxes],
                    quaternions=[_yaw_quaternion(b.yaw_rad) for b in boxes],
                    class_ids=[b.label for b in boxes],
                    labels=[b.name for b in boxes],
                    show_labels=False,
                ),
                static=True,
            )

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self.rec.flush()
        if self.mode == "rrd":
            self.rec.disconnect()


def _entity_name(name: str) -> str:
    """A tree node name as one entity-path part."""
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name) or "node"


def _pinhole(K: Any) -> rr.Pinhole:
    """A camera's frustum (optical frame: x right, y down, z forward) of intrinsics ``K``."""
    return rr.Pinhole(
        focal_length=[float(K.fx), float(K.fy)],
        principal_point=[float(K.cx), float(K.cy)],
        resolution=[int(K.width), int(K.height)],
        camera_xyz=rr.ViewCoordinates.RDF,
        image_plane_distance=0.5,
    )
