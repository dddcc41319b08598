"""Image capture at a face goal, with quality checks: sharpness (variance of the Laplacian),
distance to the surface (depth), view angle to the face normal (plane fit on depth), share of
column pixels. A failing image is retaken; after ``max_retakes`` the node fails so the tree can
re-align.

The checks run on the perception frame (colour, depth, labels); the image stored is the robot's
inspection stream (``Robot.capture_image``: the D435's 1920x1080 colour in the simulator and on
ROS 2) when it has one, else the perception frame. Each record says where the image lies on the
face by the coverage model (``mapping.coverage``): the GSD and view angle where the optical axis
meets the face, and the face region imaged at the target GSD. ``CaptureViewImage`` takes the one
image of a planned view (``behaviors.viewing``) at its stand-off and tilt.

The pose a record stores (``T_map_cam``) is the stored image's camera: the inspection camera's
(``Robot.T_base_inspection_at``, on a mast where there is one) for an inspection image, the
perception camera's for a perception frame. On a mast the tilt head turns the inspection camera
alone, so the checks expect the perception frame level whatever the view's tilt; a planned view
of a mast camera with depth of its own is checked on that depth instead (``_checks``)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from behaviors.action import RUNNING, SUCCEEDED, ActionLeaf, Outcome, failed
from behaviors.base import READ, WRITE, port
from behaviors.viewing import FaceViews, estimate_face
from behaviors.world_model import Target, wrap_angle
from core.camera import CameraIntrinsics, RgbdFrame
from mapping.coverage import CoverageParams, FaceSurface, view_gsd
from perception.image_quality import (
    ImageQuality,
    QualityLimits,
    check_quality,
    face_in_depth,
    frame_digest,
    image_quality,
    sharpness,
)

MIN_FACE_IN_VIEW = 0.1
"""A mast view's inspection depth must show the planned face over at least this share of the
image (``face_in_depth``) ..."""
MIN_FACE_AGREE = 0.6
"""... and agree with its planned depth over at least this share of those pixels."""


@dataclass(frozen=True, eq=False)
class InspectionImage:
    """One image of the inspection stream, shaped like the frame the capture sink stores."""

    t: float
    rgb: np.ndarray
    """(H, W, 3) uint8, RGB order."""
    intrinsics: CameraIntrinsics
    depth_m: None = None
    gt_labels: None = None


@dataclass(frozen=True)
class OnFace:
    """Where one image lies on a face, by the coverage model."""

    gsd_mm: float | None
    """GSD where the optical axis meets the face plane (None: it does not, in front)."""
    view_angle_deg: float | None
    """Angle between the line of sight and the face normal there."""
    region: list[float] | None = field(default=None)
    """[s_min, s_max, z_min, z_max] (m; s along the face from its centre, z above the floor)
    of the face cells imaged at the target GSD within the view-angle limit (None: none)."""


def image_on_face(
    T_cam: np.ndarray, K: CameraIntrinsics, face: FaceSurface, cp: CoverageParams | None = None
) -> OnFace:
    """GSD and view angle at the image centre on ``face`` and the region it images at the target
    GSD (``mapping.coverage.view_gsd``); ``T_cam`` in the face's frame."""
    cp = cp or CoverageParams()
    T = np.asarray(T_cam, dtype=float)
    o, axis = T[:3, 3], T[:3, 2]
    n = np.array([face.normal_xy[0], face.normal_xy[1], 0.0])
    c = np.array([face.center_xy[0], face.center_xy[1], 0.0])
    gsd_mm = angle_deg = None
    den = float(axis @ n)
    if den < -1e-9:  # the optical axis runs towards the face's outward side
        lam = float((c - o) @ n) / den
        if lam > 0:
            hit = o + lam * axis
            _, gsd, ang = view_gsd(hit[None], face.normal_xy, T, K)
            if np.isfinite(gsd[0]):
                gsd_mm = round(float(gsd[0]) * 1e3, 4)
                angle_deg = round(math.degrees(float(ang[0])), 2)
    xyz, sz = face.cells(cp.cell_m)
    visible, gsd_c, ang_c = view_gsd(xyz, face.normal_xy, T, K, cp.margin_px)
    ok = visible & (gsd_c <= cp.target_gsd_m) & (ang_c <= cp.max_view_angle_rad)
    region = None
    if ok.any():
        h = cp.cell_m / 2
        s_, z_ = sz[ok, 0], sz[ok, 1]
        region = [
            round(float(v), 3) for v in (s_.min() - h, s_.max() + h, z_.min() - h, z_.max() + h)
        ]
    return OnFace(gsd_mm, angle_deg, region)


def reaim_offset_rad(step: int, step_rad: float) -> float:
    """Yaw offset of the ``step``-th view of a face from the first (0, +d, -d, +2d, -2d, ...):
    each view differs from every earlier one, and they stay balanced about the aligned view so
    the face stays centred on average."""
    if step <= 0:
        return 0.0
    k = (step + 1) // 2
    return step_rad * k * (1.0 if step % 2 else -1.0)


class CaptureImages(ActionLeaf):
    """Take ``count`` images of the face of ``target`` with the robot standing still; each must
    pass the quality checks (``retakes`` tries per image). Stores every accepted image through
    the world model's capture sink and marks the face done on SUCCESS. When it gives up on a
    face whose goal AlignToFace had shifted along it, the shift is undone: images that fail
    where a measurement sent the robot say the measurement was wrong.

    Between two images of a face the robot turns in place by a small yaw step (``reaim_deg``;
    offsets 0, +d, -d, +2d, ... from the first view, on the odometry heading) and settles again,
    so that each image is a view of its own: standing still, a deterministic simulator renders
    the same bytes every time. An image byte-identical to one already stored for the face (a
    camera that repeats its last frame, a robot that could not turn) is not stored; the robot
    steps on instead, and after ``max_retakes`` such repeats the face is done with the distinct
    images it has.

    With ``on_the_turn`` the images after the first are taken while the robot turns on at the
    slowest re-aim rate, one per fresh frame that passes the checks (offsets 0, +d, +2d, ...
    with d the turn over one frame): no stop and no settle between them, since a steady slow
    turn blurs nothing the sharpness check would pass anyway. The first image failing on the
    turn stops it: the rest are taken standing, with the settle and re-aim steps.

    The image stored is the inspection stream's (``Robot.capture_image``) taken once the
    perception frame has passed the checks, when the robot has that stream and ``stream`` is
    ``inspection``; else (``frame``) the perception frame itself."""

    INPUT_PORTS = {
        "target": port(Target, None, "face being photographed"),
        "count": port(int, 3, "images per face", ge=1),
        "standoff_m": port(float, -1.0, "stand-off distance; <= 0: the mission's"),
        "settle_s": port(float, 0.3, "wait this long after stopping", ge=0.0),
        "max_retakes": port(int, 5, "failed images before giving up (re-align)", ge=0),
        "min_sharpness": port(float, 30.0, "variance of the Laplacian", ge=0.0),
        "distance_tol_m": port(float, 0.2, "allowed error of the camera-to-face distance", gt=0.0),
        "max_view_angle_deg": port(
            float, 20.0, "largest angle to the face normal", gt=0.0, le=90.0
        ),
        "min_column_share": port(float, 0.3, "smallest share of column pixels", ge=0.0, le=1.0),
        "timeout_s": port(float, 20.0, "give up when no good image came in this long", gt=0.0),
        "reaim_deg": port(
            float, 2.0, "yaw step between the images of a face (0: none)", ge=0.0, le=10.0
        ),
        "stream": port(
            str, "inspection", "inspection (full resolution, where there is one) | frame"
        ),
        "on_the_turn": port(
            bool, False, "images after the first on consecutive frames of a slow turn"
        ),
    }
    BELIEFS = {"perception": READ, "costmap": READ, "faces": WRITE, "log": WRITE}
    OUTPUT_PORTS: dict = {}

    REAIM_TOL_RAD = math.radians(0.3)
    """A re-aim step ends this close to its heading (or once past it)."""
    REAIM_W_RADPS = (0.175, 0.3)
    """Slowest and fastest turn of a re-aim step (rad/s): a 2-degree step takes two 0.1 s
    ticks; slower only costs time, the settle and the sharpness check guard the image."""
    REAIM_TIMEOUT_S = 3.0
    """A step that has not arrived by then ends where the robot is (the digest check still
    refuses a repeated image)."""

    def __init__(self, name: str = "", **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        # digests of the images stored per face, kept over every run of this node
        self._digests: dict[tuple[int, int], set[bytes]] = {}

    def start(self) -> Outcome:
        wm = self.world
        wm.services.robot.stop()
        self._t_stop = wm.now()
        self._taken = 0
        self._failed = 0
        self._repeats = 0
        self._last_frame_tick = wm.perception.frame_tick
        self._yaw0 = wm.services.robot.get_odometry().pose.yaw
        self._step = 0
        self._reaim: tuple[float, float, float] | None = None
        """(heading, sign of the first error, start time) of the re-aim step under way."""
        self._turn_w = 0.0
        """Yaw rate of the turn the images are taken on (``on_the_turn``; 0: standing)."""
        return RUNNING

    def _views(self) -> FaceViews | None:
        """The planned views this capture serves (``CaptureViewImage``); None: a face goal."""
        return None

    def _checks(self) -> tuple[ImageQuality, list[str]]:
        """What the checks measure and which fail. A planned view of an inspection camera with
        a mount and a depth stream of its own (a mast, a lift: ``Robot.capture_depth``) is
        checked on that camera's depth, the image being stored (the perception frame on the
        base looks level at another part of the scene): the face must be in view and its depth
        where the plan put it (``face_in_depth``; a view of the face's top has the cap in the
        image, which a plane fitted to the central window would mix in); sharpness stays the
        perception frame's (its limit is tuned on those frames). Anything else is checked on
        the perception frame and its labels (``check_quality``)."""
        wm = self.world
        views = self._views()
        robot = wm.services.robot
        frame = wm.perception.frame
        if (
            views is not None
            and views.current is not None
            and self.inp("stream") == "inspection"
            and robot.spec.inspection_camera.mount is not None
        ):
            got = robot.capture_depth()
            if got is not None:
                depth, K = got
                q = image_quality(RgbdFrame(wm.now(), frame.rgb, depth, K), None)
                T_map_cam = wm.perception.pose.T() @ robot.T_base_inspection_at(robot.tilt_rad())
                f = views.face
                seen = face_in_depth(
                    depth, K, T_map_cam, f.center_xy, f.normal_xy, f.width_m, f.z0_m, f.z1_m
                )
                failed = [] if q.sharpness >= self.inp("min_sharpness") else ["sharpness"]
                if seen.in_view < MIN_FACE_IN_VIEW:
                    failed.append("face_in_view")
                elif not seen.agree >= MIN_FACE_AGREE:
                    failed.append("face_depth")
                return q, failed
        q = image_quality(frame, wm.perception.labels)
        return q, check_quality(q, self._limits())

    def _limits(self) -> QualityLimits:
        """The perception frame's checks' limits: for a planned view, its stand-off and tilt as
        that camera sees them (tilted only where the head carries it)."""
        wm = self.world
        views = self._views()
        if views is not None and views.current is not None:
            v = views.current
            spec = wm.services.robot.spec
            # the perception frame's tilt: the view's where the head carries that camera too
            on_head = spec.tilt_head is None or spec.perception_on_head
            tilt = v.tilt_rad if on_head else 0.0
            return QualityLimits(
                min_sharpness=self.inp("min_sharpness"),
                expected_distance_m=v.standoff_m / max(math.cos(tilt), 0.1),
                distance_tol_m=self.inp("distance_tol_m"),
                max_view_angle_rad=math.radians(self.inp("max_view_angle_deg")),
                min_column_share=self.inp("min_column_share"),
                expected_view_angle_rad=abs(tilt),
            )
        cam_x = float(wm.services.robot.T_base_cam[0, 3])
        return QualityLimits(
            min_sharpness=self.inp("min_sharpness"),
            expected_distance_m=self._reach() - cam_x,
            distance_tol_m=self.inp("distance_tol_m"),
            max_view_angle_rad=math.radians(self.inp("max_view_angle_deg")),
            min_column_share=self.inp("min_column_share"),
        )

    def _standoff(self) -> float:
        s = float(self.inp("standoff_m"))
        return s if s > 0 else self.world.services.params.standoff_m

    def _reach(self) -> float:
        """Wanted distance from the robot to the face centre: the stand-off, or where
        NavigateTo stood the robot at a pose of the face's viewpoint region other than the
        nominal one, the distance from that pose to the face centre (what CorrectStandoff
        drives to: checked against the stand-off, every image from there fails on distance)."""
        target: Target = self.inp("target")
        vp = self.world.faces.viewpoints.get(target.key())
        if vp is None or vp.nominal:
            return self._standoff()
        return float(math.hypot(vp.standoff_m, vp.lateral_m))

    def _begin_reaim(self) -> None:
        """Start the turn to the next view of the face (none when ``reaim_deg`` is 0)."""
        self._step += 1
        step_rad = math.radians(float(self.inp("reaim_deg")))
        if step_rad <= 0.0:
            return
        heading = wrap_angle(self._yaw0 + reaim_offset_rad(self._step, step_rad))
        err = wrap_angle(heading - self.world.services.robot.get_odometry().pose.yaw)
        self._reaim = (heading, math.copysign(1.0, err), self.world.now())

    def _reaim_done(self) -> bool:
        """Turn towards the re-aim heading; True (robot stopped, settling) once there."""
        assert self._reaim is not None
        wm = self.world
        heading, sign, t0 = self._reaim
        err = wrap_angle(heading - wm.services.robot.get_odometry().pose.yaw)
        arrived = abs(err) <= self.REAIM_TOL_RAD or err * sign < 0.0
        if not arrived and wm.now() - t0 <= self.REAIM_TIMEOUT_S:
            w_min, w_max = self.REAIM_W_RADPS
            w = float(np.clip(1.5 * err, -w_max, w_max))
            wm.services.robot.drive(0.0, math.copysign(max(abs(w), w_min), err))
            return False
        self._reaim = None
        wm.services.robot.stop()
        self._t_stop = wm.now()  # settle again, and the timeout counts from here
        return True

    def step(self) -> Outcome:
        wm = self.world
        target: Target = self.inp("target")
        if self._turn_w != 0.0:
            wm.services.robot.drive(0.0, self._turn_w)  # on the turn: no settle
        else:
            if self._reaim is not None and not self._reaim_done():
                return RUNNING
            wm.services.robot.stop()
            if wm.now() - self._t_stop < self.inp("settle_s"):
                return RUNNING
        if wm.now() - self._t_stop > self.inp("timeout_s"):
            wm.event("capture", f"C{target.column_id} f{target.face}: no usable frame")
            return failed(None, "no usable frame in time")
        if wm.perception.frame is None or wm.perception.frame_tick == self._last_frame_tick:
            return RUNNING  # wait for a fresh frame taken while standing still
        self._last_frame_tick = wm.perception.frame_tick
        q, checks = self._checks()
        if checks:
            self._failed += 1
            retake = f"retake ({', '.join(checks)})"
            if self._turn_w != 0.0:  # the turn spoils the images: the rest standing
                self._turn_w = 0.0
                wm.services.robot.stop()
                self._t_stop = wm.now()
            if self._failed > self.inp("max_retakes"):
                wm.event("capture", f"C{target.column_id} f{target.face}: failed {checks}")
                if wm.clear_shift(target.key()):
                    # images fail where a measured shift along the face sent the robot: the
                    # measurement was wrong
                    wm.event("align", f"C{target.column_id} f{target.face}: goal shift undone")
                return failed(None, retake)
            return Outcome.running(retake)
        stored = self._digests.setdefault(target.key(), set())
        image = self._image()
        digest = frame_digest(image.rgb)
        if digest in stored:
            self._repeats += 1
            self.feedback_message = "same image as one already stored: stepping on"
            if self._repeats > self.inp("max_retakes"):
                n = len(stored)
                return self._finish(target, f"only {n} distinct image{'s' * (n != 1)}")
            if self._turn_w == 0.0:  # on the turn the next frame is another view anyway
                self._begin_reaim()
            return RUNNING
        self._store(target, q, image)
        stored.add(digest)
        self._taken += 1
        self._failed = 0
        self._t_stop = wm.now() - self.inp("settle_s")  # the timeout counts per image
        if self._taken >= self.inp("count"):
            return self._finish(target, f"{self._taken} images")
        if self._turn_w == 0.0 and self._taken == 1 and self._turn_first():
            return RUNNING
        if self._turn_w == 0.0:
            self._begin_reaim()
        return RUNNING

    def _turn_first(self) -> bool:
        """Start the turn the next images are taken on (``on_the_turn``, a re-aim step > 0);
        False when they are taken standing."""
        if not self.inp("on_the_turn") or float(self.inp("reaim_deg")) <= 0.0:
            return False
        self._turn_w = self.REAIM_W_RADPS[0]
        self.world.services.robot.drive(0.0, self._turn_w)
        return True

    def _image(self) -> Any:
        """The image to store: one from the inspection stream, or the perception frame."""
        wm = self.world
        if self.inp("stream") == "inspection":
            got = wm.services.robot.capture_image()
            if got is not None:
                rgb, K = got
                return InspectionImage(wm.now(), rgb, K)
        return wm.perception.frame

    def _on_face(self, target: Target, T_map_cam: np.ndarray, K: CameraIntrinsics) -> OnFace:
        """Where the image lies on the face: the planned face, else the box's side."""
        views = self._views()
        face: FaceSurface | None = None
        if views is not None:
            face = views.face
        else:
            col = self.world.column(target.column_id)
            est = None if col is None else estimate_face(col, target.face)
            face = None if est is None else est[0]
        if face is None:
            return OnFace(None, None, None)
        return image_on_face(T_map_cam, K, face)

    def _store(self, target: Target, q: ImageQuality, image: Any) -> None:
        """Hand the image and its metadata to the capture sink (and the live view)."""
        wm = self.world
        robot = wm.services.robot
        tilt = float(robot.tilt_rad())
        inspection = isinstance(image, InspectionImage)
        # the stored image's camera: the inspection camera (on a mast, where there is one)
        T_base = robot.T_base_inspection_at(tilt) if inspection else robot.T_base_cam_at(tilt)
        T_map_cam = wm.perception.pose.T() @ T_base
        K = image.intrinsics
        views = self._views()
        if views is not None and views.current is not None:
            v = views.current
            goal_list: list[float] | None = [round(float(x), 4) for x in (v.x, v.y, v.yaw)]
        else:
            goal = wm.goal_for(target, self._standoff())
            goal_list = (
                None
                if goal is None
                else [round(float(goal.x), 4), round(float(goal.y), 4), round(float(goal.yaw), 4)]
            )
        on_face = self._on_face(target, T_map_cam, K)
        meta = {
            "column": int(target.column_id),
            "face": int(target.face),
            "t": round(wm.now(), 3),
            "pose": [round(v, 4) for v in wm.perception.pose.as_list()],
            "goal": goal_list,
            "quality": q.as_dict(),
            "retakes": self._failed,
            "stream": "inspection" if inspection else "frame",
            "T_map_cam": [round(float(x), 6) for x in T_map_cam.ravel()],
            "tilt_rad": round(tilt, 5),
            "gsd_mm": on_face.gsd_mm,
            "view_angle_deg": on_face.view_angle_deg,
            "sharpness": round(sharpness(image.rgb), 2),
            "face_region": on_face.region,
        }
        if views is not None and views.current is not None:
            v = views.current
            meta["view"] = {
                "index": views.index,
                "of": len(views.plan.views),
                "standoff_m": round(v.standoff_m, 3),
                "lateral_m": round(v.lateral_m, 3),
                "tilt_rad": round(v.tilt_rad, 5),
            }
        col = wm.column(target.column_id)
        if col is not None:
            meta["column_xy"] = [round(float(v), 4) for v in np.asarray(col.box.center_xy)]
        if wm.services.capture_sink is not None:
            wm.services.capture_sink(target, image, wm.perception.labels, meta)
        if wm.services.viz is not None:
            wm.services.viz.log_capture(wm.now(), image.rgb, meta)

    def _finish(self, target: Target, what: str) -> Outcome:
        wm = self.world
        views = self._views()
        if views is not None:  # one view of a plan: the face is done when the plan is
            if self._taken == 0:
                return failed(None, what)
            views.note_taken()
            return SUCCEEDED
        wm.mark_done(target)
        wm.event("capture", f"C{target.column_id} f{target.face}: {what}")
        return SUCCEEDED


class CaptureViewImage(CaptureImages):
    """Take the image of the current view of ``views`` (NextView): robot at the view's pose,
    camera at its tilt. The checks expect the view's geometry (depth on the optical axis
    ``standoff / cos(tilt)``, plane tilted by the view's tilt); the face is not marked done (the
    plan's last view does that: FinishFaceViews). SUCCESS once stored, FAILURE when no image
    passes (the tree counts the view as missed)."""

    INPUT_PORTS = {
        **CaptureImages.INPUT_PORTS,
        "views": port(FaceViews, None, "the face's plan (NextView set the current view)"),
        "count": port(int, 1, "images of the view", ge=1),
        "reaim_deg": port(
            float, 1.0, "yaw step when an image repeats a stored one (0: none)", ge=0.0, le=10.0
        ),
    }

    def _views(self) -> FaceViews | None:
        views: FaceViews = self.inp("views")
        return views
