"""The RGB-D SLAM front end: tracking against a local map, keyframes, BA hand-off, relocalisation."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
from scipy.spatial import cKDTree

from core.camera import CameraIntrinsics, RgbdFrame, backproject, undistort_pixels
from core.geometry import Pose2D
from perception.slam import bundle, compass, loop, motion
from perception.slam.features import Features, extract, make_fill_orb, make_orb
from perception.slam.geometry import (
    Camera,
    base_to_camera_information,
    inv,
    orthonormalize,
    planar_pose,
    pose_delta,
    refine_pose,
    so3_exp,
    so3_log,
    transform,
)
from perception.slam.mapstore import Keyframe, KeyframeStore, MapPoints
from perception.slam.matching import in_frustum, match_descriptors, match_projection, pnp_ransac
from perception.slam.types import SlamParams, TrackingState, TrackResult

_Tracked = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""(T_map_cam, keypoint indices, point ids, ids of the points in the frustum)."""


class Slam:
    """Feature-based RGB-D SLAM with persistent map-point ids (ORB-SLAM's RGB-D mode in spirit).

    With ``T_base_cam`` the map frame is base_footprint at the first frame, so
    ``T_map_cam(0) = T_base_cam``; wheel odometry passed to ``track`` then predicts the motion.
    """

    def __init__(
        self,
        K: CameraIntrinsics,
        params: SlamParams | None = None,
        T_base_cam: np.ndarray | None = None,
    ) -> None:
        self.K = K
        self._pinhole = K.pinhole()
        """The model of the undistorted keypoints every geometric step works with."""
        self.params = params or SlamParams()
        self.T_base_cam = None if T_base_cam is None else np.asarray(T_base_cam, dtype=np.float64)
        p = self.params
        self.cam = Camera(K.fx, K.fy, K.cx, K.cy, p.virtual_baseline_m * K.fx)
        self.points = MapPoints()
        self.keyframes = KeyframeStore()
        self._orb = make_orb(p)
        self._fill_orb = make_fill_orb(p)
        self._sigma = p.scale_factor ** np.arange(p.n_levels, dtype=np.float64)
        self._ba = bundle.BaRunner(p.ba_async)
        self._culled: list[np.ndarray] = []
        self._frames: list[tuple[float, int, np.ndarray]] = []
        """(t, reference keyframe, T_kf_cam) per tracked frame: poses follow BA corrections."""
        self._last_t: float | None = None
        self._last_T: np.ndarray | None = None
        self._last_ok_t: float | None = None
        self._first: tuple[Features, RgbdFrame] | None = None
        """The first keyframe's raw keypoints and frame, until a velocity retimes them."""
        self._twist: np.ndarray | None = None
        """(v, w) per second between the last two tracked frames, unsmoothed (``motion``)."""
        self._vel: tuple[np.ndarray, float] | None = None
        """(twist (6,) per second as (v, w) in the camera frame, from the last two frames)."""
        self._odom_at_last: Pose2D | None = None
        self._odom_now: Pose2D | None = None
        """Odometry of the frame being tracked (kept with a keyframe made of it)."""
        self._lost = False
        self._ref_kf: Keyframe | None = None
        self._corrections: dict[int, np.ndarray] | None = None
        """What the last map correction did to each keyframe, until a result reports it."""
        self._prior: tuple | None = None
        """Odometry pose prior of the frame being tracked (``_odom_prior``)."""
        self._since_kf = 0
        self.stats = {
            "frames": 0,
            "tracked": 0,
            "lost": 0,
            "relocalised": 0,
            "reanchored": 0,
            "ba_runs": 0,
            "ba_rejected": 0,
            "loop_tries": 0,
            "loop_matches": 0,
            "loops": 0,
            "loop_consistent": 0,
            "compass_fixes": 0,
            "compass_corrections": 0,
            "tight_passes": 0,
        }
        self._kf_path: list[float] = []
        """Distance driven (camera centre, metres) up to each keyframe, by keyframe index."""
        self._last_loop_kf = -(10**9)
        self._loop_pending: tuple[int, np.ndarray] | None = None
        """(keyframe index, map correction) of a loop match waiting for its confirmation."""
        self._compass_ref: float | None = None
        """Direction of the wall family (folded modulo 90 degrees, rad) at the start."""
        self._compass_anchor = 0
        """Newest keyframe whose yaw agreed with the walls: the fixed end of a correction."""
        self._compass_pending: tuple[int, float] | None = None

    # ------------------------------------------------------------------ public API

    def track(
        self, frame: RgbdFrame, odom: Pose2D | None = None, twist: np.ndarray | None = None
    ) -> TrackResult:
        """Place one frame in the map (and grow the map); never returns a guessed pose.

        ``twist``: the camera's (v, w) per second in its own frame at the frame's time where it
        is known (an offline second pass, ``offline.central_twists``); otherwise the timing
        compensation (``motion``) estimates it from the tracked poses."""
        self._check(frame)
        self._apply_ba(self._ba.poll())
        self._last_t = frame.t
        self._odom_now = odom
        self.stats["frames"] += 1
        gray = cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2GRAY)
        raw = extract(self._orb, gray, frame.depth_m, self.params, self._fill_orb)
        known = twist is not None
        if twist is None and not self._lost:
            twist = self._twist
        feats = self._at_frame_time(raw, frame, twist)
        if len(self.keyframes) == 0:
            res = self._initialise(frame.t, feats, odom)
            if res.state is TrackingState.OK and self._timing_matters(frame):
                self._first = None if known else (raw, frame)
            return res
        pred, good = self._predict(frame.t, odom)
        self._prior = self._odom_prior(pred, odom) if good else None
        wheels = good and odom is not None and self._odom_at_last is not None  # by the wheels
        tracked = self._track_local_map(feats, pred, good, one_pass=wheels)
        relocalised = False
        if tracked is None:
            tracked = self._relocalise(feats, pred)
            relocalised = tracked is not None
        if tracked is not None and good:
            # with a trusted prediction, a pose far from it is a wrong association, not a pose
            d_t, d_r = pose_delta(pred, tracked[0])
            lim = 0.2 if relocalised else 1.0
            if d_t > lim * self.params.max_jump_m or d_r > lim * self.params.max_jump_rad:
                tracked = None
        if tracked is not None and relocalised:
            self.stats["relocalised"] += 1
        if tracked is None:
            self._lost = True
            self.stats["lost"] += 1
            if self._reanchor(frame.t, feats, pred, odom):
                self.stats["lost"] -= 1
                T = self._last_T
                assert T is not None and self._ref_kf is not None
                self._frames.append((frame.t, self._ref_kf.index, np.eye(4)))
                kp = np.flatnonzero(self._ref_kf.point_ids >= 0)
                obs = (kp, self._ref_kf.point_ids[kp])
                return self._result(frame.t, TrackingState.OK, T, feats, obs, True)
            return self._result(frame.t, TrackingState.LOST, None, feats, None, False)
        T, kp, pid, seen = tracked
        if self._timing_matters(frame) and not self._lost and not relocalised and not known:
            # again with the velocity this frame's own pose gives: the prediction's is last
            # frame's, and a hand-held camera changes its turn rate from frame to frame
            twist = self._interval_twist(frame.t, T)
            if self._first is not None and twist is not None:
                self._retime_first(twist)
            again = self._at_frame_time(raw, frame, twist)
            redone = self._refine(again, T, kp, pid, seen)
            if redone is not None:
                feats, (T, kp, pid, seen) = again, redone
        self.points.n_visible[seen] += 1
        self.points.n_found[pid] += 1
        if self.params.refresh_descriptors:
            self.points.desc[pid] = feats.desc[kp]
        self._update_motion(frame.t, T, odom)
        self.stats["tracked"] += 1
        is_kf = self._need_keyframe(T, len(pid))
        corrected, kind = False, ""
        if is_kf:
            kf = self._insert_keyframe(frame.t, T, feats, kp, pid)
            corrected = self._close_loop(kf, seen)
            kind = "loop" if corrected else ""
            if not corrected and self.params.compass:
                corrected = self._compass_check(kf, frame.depth_m)
                kind = "compass" if corrected else ""
            T, pid = kf.T_map_cam.copy(), kf.point_ids[kp]
        ref = self._ref_kf
        assert ref is not None
        self._frames.append((frame.t, ref.index, np.eye(4) if is_kf else inv(ref.T_map_cam) @ T))
        return self._result(frame.t, TrackingState.OK, T, feats, (kp, pid), is_kf, corrected, kind)

    def map_points(self) -> tuple[np.ndarray, np.ndarray]:
        """Ids (M,) and map-frame positions (M, 3) of all live map points."""
        ids = self.points.alive_ids()
        return ids, self.points.xyz[ids].copy()

    def pop_culled_ids(self) -> np.ndarray:
        """Ids culled since the last call (the mission drops their votes)."""
        out = np.concatenate(self._culled) if self._culled else np.zeros(0, np.int64)
        self._culled = []
        return out.astype(np.int64)

    def trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """Stamps (N,) and T_map_cam (N, 4, 4) of every tracked frame, with BA corrections."""
        if not self._frames:
            return np.zeros(0), np.zeros((0, 4, 4))
        stamps = np.array([f[0] for f in self._frames])
        kfs = self.keyframes.frames
        poses = np.array([kfs[k].T_map_cam @ T_rel for _, k, T_rel in self._frames])
        return stamps, poses

    def relocate(
        self, frame: RgbdFrame, T_map_cam: np.ndarray, twist: np.ndarray | None = None
    ) -> np.ndarray | None:
        """``frame``'s pose solved again against the map as it stands now, from ``T_map_cam``
        (its tracked pose), without changing the map or the tracking state; None when it does
        not hold (``offline.refine_trajectory``). ``twist``: the frame's velocity, as ``track``."""
        gray = cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2GRAY)
        raw = extract(self._orb, gray, frame.depth_m, self.params, self._fill_orb)
        feats = self._at_frame_time(raw, frame, twist)
        saved, self._prior = self._prior, None
        try:
            tracked = self._track_local_map(feats, T_map_cam, True)
        finally:
            self._prior = saved
        return None if tracked is None else tracked[0]

    def finish(self) -> None:
        """Wait for a running BA and apply it (offline use, before reading the trajectory)."""
        self._apply_ba(self._ba.poll(wait=True))

    def close(self) -> None:
        """Stop the BA worker; safe to call twice."""
        self._ba.close()

    # ------------------------------------------------------------------ steps

    def _check(self, frame: RgbdFrame) -> None:
        h, w = self.K.height, self.K.width
        if frame.rgb.shape != (h, w, 3) or frame.depth_m.shape != (h, w):
            raise ValueError(
                f"frame t={frame.t:.6f}: rgb {frame.rgb.shape} / depth {frame.depth_m.shape} "
                f"differ from the camera's {w}x{h}"
            )
        if self._last_t is not None and frame.t <= self._last_t:
            raise ValueError(
                f"frame t={frame.t:.6f}: not after the previous frame ({self._last_t:.6f})"
            )

    def _timing_matters(self, frame: RgbdFrame) -> bool:
        p = self.params
        depth_dt = 0.0 if frame.depth_t is None else frame.depth_t - frame.t
        return p.motion_compensation and (depth_dt != 0.0 or bool(p.rolling_shutter_s))

    def _at_frame_time(self, raw: Features, frame: RgbdFrame, twist: np.ndarray | None) -> Features:
        """Undistorted keypoints and their depths at the frame's timestamp (``motion``)."""
        p = self.params
        if not self._timing_matters(frame) or twist is None:
            # the depths ``extract`` read at the keypoints' pixels stand
            if not self.K.distorted:
                return raw
            return replace(raw, uv=undistort_pixels(raw.uv, self.K), image_uv=raw.uv)
        depth_dt = 0.0 if frame.depth_t is None else frame.depth_t - frame.t
        return motion.at_frame_time(
            raw.uv, raw.octave, raw.desc, frame.depth_m, self.K, p, twist, depth_dt,
            p.rolling_shutter_s or 0.0,
        )  # fmt: skip

    def _retime_first(self, twist: np.ndarray) -> None:
        """The first keyframe was made before any velocity was known: its keypoints and points
        again, with the velocity of the first interval (or its rows and depths stay skewed
        against every later, compensated frame: 2 cm on the TUM fr1/xyz pair at 20 ms)."""
        assert self._first is not None
        raw, frame = self._first
        self._first = None
        kf = self.keyframes.frames[0]
        feats = self._at_frame_time(raw, frame, twist)
        kp = np.flatnonzero(kf.point_ids >= 0)
        pid = kf.point_ids[kp]
        mine = (self.points.first_kf[pid] == 0) & (feats.depth_m[kp] > 0)
        kp, pid = kp[mine], pid[mine]
        xyz_c = backproject(feats.uv[kp, 0], feats.uv[kp, 1], feats.depth_m[kp], self._pinhole)
        self.points.xyz[pid] = transform(kf.T_map_cam, xyz_c)
        kf.feats = feats

    def _interval_twist(self, t: float, T: np.ndarray) -> np.ndarray | None:
        """(v, w) per second in the camera frame from the last tracked frame to ``T`` at ``t``."""
        if self._last_T is None or self._last_ok_t is None or t - self._last_ok_t <= 1e-6:
            return None
        D = inv(self._last_T) @ T
        return np.r_[D[:3, 3], so3_log(D[:3, :3])] / (t - self._last_ok_t)

    def _initialise(self, t: float, feats: Features, odom: Pose2D | None) -> TrackResult:
        if int((feats.depth_m > 0).sum()) < self.params.min_init_points:
            return self._result(t, TrackingState.INITIALISING, None, feats, None, False)
        T0 = np.eye(4) if self.T_base_cam is None else self.T_base_cam.copy()
        kf = self._insert_keyframe(
            t, T0, feats, np.zeros(0, np.int64), np.zeros(0, np.int64), init=True
        )
        self._update_motion(t, T0, odom)
        self._frames.append((t, kf.index, np.eye(4)))
        self.stats["tracked"] += 1
        kp = np.flatnonzero(kf.point_ids >= 0)
        return self._result(t, TrackingState.OK, T0, feats, (kp, kf.point_ids[kp]), True)

    def _predict(self, t: float, odom: Pose2D | None) -> tuple[np.ndarray, bool]:
        """Predicted T_map_cam and whether it is trustworthy (the previous frame was tracked)."""
        assert self._last_T is not None and self._last_ok_t is not None
        T = self._last_T
        if odom is not None and self._odom_at_last is not None and self.T_base_cam is not None:
            D_base = inv(self._odom_at_last.T()) @ odom.T()
            return T @ inv(self.T_base_cam) @ D_base @ self.T_base_cam, not self._lost
        dt = t - self._last_ok_t
        if self._vel is None or (self._lost and dt > self.params.coast_s):
            return T.copy(), False
        # constant velocity; while lost it still extrapolates (a robot keeps moving), untrusted
        twist, _ = self._vel
        D = np.eye(4)
        D[:3, :3] = so3_exp(twist[3:] * dt)
        D[:3, 3] = twist[:3] * dt
        return T @ D, not self._lost

    def _odom_prior(self, pred: np.ndarray, odom: Pose2D | None) -> tuple | None:
        """(T_cam_map, information) of the odometry's prediction, or None without odometry."""
        p = self.params
        if not p.odom_prior or odom is None or self._odom_at_last is None:
            return None
        if self.T_base_cam is None:
            return None
        D = inv(self._odom_at_last.T()) @ odom.T()
        s_t, s_y, s_yaw = self._odom_sigmas(D, 1)
        s_tilt = p.odom_sigma_tilt_rad
        s_z = s_t
        if p.planar_prior:  # height and tilt about the floor's, not about the last frame's
            pred = planar_pose(pred, self.T_base_cam)
            s_z, s_tilt = p.planar_sigma_m, p.planar_sigma_tilt_rad
        # information in the base frame (x fwd, y left, z up; yaw about z), then to the camera's
        info_b = np.diag(
            [1 / s_t**2, 1 / s_y**2, 1 / s_z**2, 1 / s_tilt**2, 1 / s_tilt**2, 1 / s_yaw**2]
        )
        return inv(pred), base_to_camera_information(info_b, self.T_base_cam)

    def _odom_sigmas(self, D: np.ndarray, frames: int) -> tuple[float, float, float]:
        """Sigmas (along, sideways, yaw) of the odometry's base motion ``D`` over ``frames``
        frames: a floor per frame that adds up as a random walk, plus a share of the distance
        driven and of the angle turned."""
        p = self.params
        moved = float(np.hypot(D[0, 3], D[1, 3]))
        turned = abs(float(np.arctan2(D[1, 0], D[0, 0])))
        yaw_turn = p.odom_sigma_turn if p.odom_sigma_yaw_turn is None else p.odom_sigma_yaw_turn
        root = float(np.sqrt(max(1, frames)))
        s_t = p.odom_sigma_m + p.odom_sigma_turn * moved
        s_y = s_t if p.odom_sigma_sideways_m is None else p.odom_sigma_sideways_m * root
        return s_t, s_y, p.odom_sigma_rad * root + yaw_turn * turned

    def _reanchor(self, t: float, feats: Features, pred: np.ndarray, odom: Pose2D | None) -> bool:
        """After ``reanchor_after_s`` lost with wheel odometry, continue from its prediction.

        The pose is then the odometry's dead reckoning since the last tracked frame (its drift over
        that gap is the error), and a keyframe with fresh points restarts tracking there.
        """
        p = self.params
        if (
            p.reanchor_after_s is None
            or odom is None
            or self._odom_at_last is None
            or self.T_base_cam is None
            or self._last_ok_t is None
            or t - self._last_ok_t < p.reanchor_after_s
            or int((feats.depth_m > 0).sum()) < p.min_init_points
        ):
            return False
        self._insert_keyframe(t, pred, feats, np.zeros(0, np.int64), np.zeros(0, np.int64), True)
        self._vel = None
        self._update_motion(t, pred, odom)
        self.stats["reanchored"] += 1
        self.stats["tracked"] += 1
        return True

    def _update_motion(self, t: float, T: np.ndarray, odom: Pose2D | None) -> None:
        if self._last_T is not None and self._last_ok_t is not None and not self._lost:
            dt = t - self._last_ok_t
            if dt > 1e-6:
                D = inv(self._last_T) @ T
                twist = np.r_[D[:3, 3], so3_log(D[:3, :3])] / dt
                self._twist = twist
                if self._vel is not None:  # smoothed: a frame's pose noise must not steer coasting
                    twist = 0.5 * (twist + self._vel[0])
                self._vel = (twist, dt)
        self._last_T, self._last_ok_t = orthonormalize(T), t
        self._odom_at_last = odom
        self._lost = False

    def _track_local_map(
        self, feats: Features, T_guess: np.ndarray, good: bool, one_pass: bool = False
    ) -> _Tracked | None:
        """Match the local map and refine the pose from ``T_guess`` (``good``: a trusted
        prediction): one pass in the tight window when ``one_pass`` (a wheel-odometry prediction)
        and the refined pose confirms the guess (``SlamParams.tight_pass_max_shift_px``), else a
        pass in the search window, then one in the tight window from its pose."""
        p = self.params
        if len(feats) < p.min_inliers:
            return None
        tree = cKDTree(feats.uv)
        tight = 0.5 * p.search_radius_px
        if one_pass and good and p.tight_pass_max_shift_px is not None:
            one = self._project_refine(feats, tree, T_guess, tight)
            if one is not None:
                moved = _shift_px(self.cam, self.points.xyz[one[2]], T_guess, one[0])
                if moved <= p.tight_pass_max_shift_px:
                    self.stats["tight_passes"] += 1
                    return one
        radii = [p.search_radius_px, p.wide_radius_px] if good else [p.wide_radius_px]
        for r in radii:
            first = self._project_refine(feats, tree, T_guess, r)
            if first is None:
                continue
            # second pass from the refined pose: a tight window picks up the rest of the local map
            second = self._project_refine(feats, tree, first[0], tight)
            if second is not None and len(second[2]) >= len(first[2]):
                return second
            return first
        return None

    def _project_refine(
        self, feats: Features, tree: cKDTree, T_guess: np.ndarray, radius: float
    ) -> _Tracked | None:
        p = self.params
        fr = in_frustum(self.points, inv(T_guess), self.cam, (self.K.width, self.K.height), p)
        kp, pid = match_projection(fr, feats, self.points, p, radius, tree)
        if len(kp) < p.min_inliers:
            return None
        return self._refine(feats, T_guess, kp, pid, fr.ids)

    def _refine(
        self,
        feats: Features,
        T_guess: np.ndarray,
        kp: np.ndarray,
        pid: np.ndarray,
        seen: np.ndarray,
    ) -> _Tracked | None:
        p = self.params
        T_cm, inl = refine_pose(
            inv(T_guess),
            self.points.xyz[pid],
            feats.uv[kp],
            feats.depth_m[kp],
            self._sigma[feats.octave[kp]],
            self.cam,
            p.huber_px,
            p.inlier_chi2,
            prior=self._prior,
        )
        if int(inl.sum()) < p.min_inliers:
            return None
        return inv(T_cm), kp[inl], pid[inl], seen

    def _relocalise(self, feats: Features, T_guess: np.ndarray) -> _Tracked | None:
        """PnP-RANSAC against the points of the keyframes nearest to the predicted pose."""
        p = self.params
        tree = cKDTree(feats.uv) if len(feats) else None
        for kf in self.keyframes.nearest(T_guess, p.reloc_keyframes):
            ids = kf.point_ids[kf.point_ids >= 0]
            ids = ids[self.points.alive[ids]]
            q, r = match_descriptors(feats, self.points.desc[ids], p)
            if len(q) < p.reloc_min_inliers:
                continue
            sol = pnp_ransac(self.points.xyz[ids[r]], feats.uv[q], self.K.K(), p.reloc_min_inliers)
            if sol is None or tree is None:
                continue
            T = inv(sol[0])
            first = self._refine(feats, T, q[sol[1]], ids[r][sol[1]], ids)
            if first is None:
                continue
            second = self._project_refine(feats, tree, first[0], p.search_radius_px)
            if second is not None and len(second[2]) >= p.reloc_min_inliers:
                return second
        return None

    # ------------------------------------------------------------------ mapping

    def _need_keyframe(self, T: np.ndarray, n_inliers: int) -> bool:
        """ORB-SLAM's policy: the view has drifted from the reference keyframe's, and time or
        tracking weakness (or plain motion) says now."""
        p = self.params
        self._since_kf += 1
        ref = self._ref_kf
        assert ref is not None
        ref_ids = ref.point_ids[ref.point_ids >= 0]
        ref_ids = ref_ids[self.points.alive[ref_ids]]
        if len(self.keyframes) > 2:
            ref_ids = ref_ids[self.points.n_obs[ref_ids] >= 2]
        ref_n = len(ref_ids)
        dt, dr = pose_delta(ref.T_map_cam, T)
        if n_inliers < max(p.kf_min_inliers, 0.5 * ref_n):
            return True  # tracking is weakening: new points are needed now
        drifted = n_inliers < p.kf_tracked_ratio * ref_n
        moved = dt > p.kf_translation_m or dr > p.kf_rotation_rad
        due = self._since_kf >= p.kf_min_frames and not self._ba.busy
        return ((drifted or moved) and due) or (drifted and self._since_kf >= p.kf_max_frames)

    def _insert_keyframe(
        self,
        t: float,
        T: np.ndarray,
        feats: Features,
        kp: np.ndarray,
        pid: np.ndarray,
        init: bool = False,
    ) -> Keyframe:
        p = self.params
        pts = self.points
        point_ids = np.full(len(feats), -1, np.int64)
        point_ids[kp] = pid
        pts.desc[pid] = feats.desc[kp]
        pts.n_obs[pid] += 1
        free = np.flatnonzero((point_ids < 0) & (feats.depth_m > 0))
        limit = len(feats) if init else p.max_new_points
        free = free[np.argsort(feats.depth_m[free], kind="stable")[:limit]]  # nearest first
        index = len(self.keyframes)
        if len(free):
            xyz_c = backproject(
                feats.uv[free, 0], feats.uv[free, 1], feats.depth_m[free], self._pinhole
            )
            point_ids[free] = pts.add(
                transform(T, xyz_c), feats.desc[free], T[:3, 3], feats.octave[free], index
            )
        kf = Keyframe(
            index, t, orthonormalize(T), feats, point_ids, odom=self._odom_now,
            frame_no=self.stats["frames"],
        )  # fmt: skip
        prev = self.keyframes.frames[-1] if len(self.keyframes) else None
        step = 0.0 if prev is None else float(np.linalg.norm(T[:3, 3] - prev.T_map_cam[:3, 3]))
        self._kf_path.append((self._kf_path[-1] if self._kf_path else 0.0) + step)
        self.keyframes.add(kf)
        self._ref_kf = kf
        self._since_kf = 0
        culled = pts.cull(p.cull_min_visible, p.cull_min_found_ratio)
        if len(culled):
            self._culled.append(culled)
        if not init and not self._ba.busy and p.ba_window >= 2:
            problem = self._ba_problem(kf)
            if problem is not None and self._ba.submit(problem):
                self.stats["ba_runs"] += 1
                self._apply_ba(self._ba.poll())  # inline mode: done already
        return kf

    def _ba_problem(self, kf: Keyframe) -> bundle.BaProblem | None:
        p = self.params
        window = self.keyframes.local_window(kf, p.ba_window)
        if len(window) < 2:
            return None
        win_idx = {f.index for f in window}
        ids = np.concatenate([f.point_ids[f.point_ids >= 0] for f in window])
        ids = np.unique(ids)
        ids = ids[self.points.alive[ids]]
        if len(ids) == 0:
            return None
        covis: dict[int, int] = {}
        for f in window:
            for j, c in f.covis.items():
                if j not in win_idx:
                    covis[j] = covis.get(j, 0) + c
        fixed_idx = sorted(covis, key=lambda j: -covis[j])[: p.ba_window]
        frames = window + [self.keyframes.frames[j] for j in fixed_idx]
        fixed = np.array([f.index not in win_idx for f in frames])
        if not fixed.any() or 0 in win_idx:
            fixed[int(np.argmin([f.index for f in frames]))] = True  # the gauge
        o_kf, o_pt, o_uv, o_ur, o_sig = [], [], [], [], []
        for row, f in enumerate(frames):
            has = f.point_ids >= 0
            k_idx = np.flatnonzero(has)
            pos = np.searchsorted(ids, f.point_ids[k_idx])
            pos = np.minimum(pos, len(ids) - 1)
            keep = ids[pos] == f.point_ids[k_idx]
            k_idx, pos = k_idx[keep], pos[keep]
            d = f.feats.depth_m[k_idx]
            o_kf.append(np.full(len(k_idx), row))
            o_pt.append(pos)
            o_uv.append(f.feats.uv[k_idx])
            o_ur.append(
                np.where(
                    d > 0, f.feats.uv[k_idx, 0] - self.cam.bf / np.where(d > 0, d, 1.0), np.nan
                )
            )
            o_sig.append(self._sigma[f.feats.octave[k_idx]])
        poses = np.array([f.T_map_cam for f in frames])
        planar, planar_info = None, None
        if p.planar_prior and self.T_base_cam is not None:
            planar = np.array([planar_pose(T, self.T_base_cam) for T in poses])
            free = 1e-6  # x, y and yaw: (almost) no information
            info_b = np.diag(
                [free, free, 1 / p.planar_sigma_m**2]
                + [1 / p.planar_sigma_tilt_rad**2, 1 / p.planar_sigma_tilt_rad**2, free]
            )
            info_c = base_to_camera_information(info_b, self.T_base_cam)
            planar_info = _gtsam_order(info_c)
        pairs, motion, motion_info = self._odometry_edges(frames)
        return bundle.BaProblem(
            kf_index=np.array([f.index for f in frames]),
            poses=poses,
            planar_poses=planar,
            planar_information=planar_info,
            odom_pairs=pairs,
            odom_motion=motion,
            odom_information=motion_info,
            fixed=fixed,
            point_ids=ids,
            xyz=self.points.xyz[ids].copy(),
            obs_kf=np.concatenate(o_kf),
            obs_pt=np.concatenate(o_pt),
            obs_uv=np.concatenate(o_uv),
            obs_ur=np.concatenate(o_ur),
            obs_sigma=np.concatenate(o_sig),
            cam=(self.cam.fx, self.cam.fy, self.cam.cx, self.cam.cy, self.cam.bf),
            iterations=p.ba_iterations,
        )

    def _odometry_edges(
        self, frames: list[Keyframe]
    ) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
        """Wheel odometry between consecutive keyframes of a BA window (``ba_odometry``): rows,
        the camera's motion and its information in gtsam's (rotation, translation) order.

        The sigmas are the tracking prior's (``odom_sigma_*``) over the frames between: a view
        of nothing but floor leaves BA free to turn a window as tracking would, and the
        odometry, whose turn is the gyro's, holds it.
        """
        p = self.params
        Tbc = self.T_base_cam
        if not p.ba_odometry or not p.odom_prior or Tbc is None:
            return None, None, None
        row = {f.index: r for r, f in enumerate(frames)}
        pairs, motion, info = [], [], []
        for f in frames:
            prev = row.get(f.index - 1)
            a = frames[prev] if prev is not None else None
            if a is None or a.odom is None or f.odom is None:
                continue
            D = inv(a.odom.T()) @ f.odom.T()
            s_t, s_y, s_yaw = self._odom_sigmas(D, f.frame_no - a.frame_no)
            free = 1e-6  # height and tilt: the planar prior's
            info_b = np.diag([1 / s_t**2, 1 / s_y**2, free, free, free, 1 / s_yaw**2])
            info_c = base_to_camera_information(info_b, Tbc)
            pairs.append((prev, row[f.index]))
            motion.append(inv(Tbc) @ D @ Tbc)
            info.append(_gtsam_order(info_c))
        if not pairs:
            return None, None, None
        return np.array(pairs, np.int64), np.array(motion), np.array(info)

    def _apply_ba(self, res: bundle.BaResult | None) -> None:
        if res is None:
            return
        kfs = self.keyframes.frames
        old = np.array([kfs[i].T_map_cam for i in res.kf_index])
        moves = [pose_delta(a, b) for a, b in zip(old, res.poses)]
        p = self.params
        if (
            res.error_after > res.error_before
            or max(m[0] for m in moves) > p.ba_max_move_m
            or max(m[1] for m in moves) > p.ba_max_turn_rad
        ):
            self.stats["ba_rejected"] += 1
            return  # a local correction this large is a bad window, not a better map
        poses = np.array([orthonormalize(T) for T in res.poses])
        for i, T in zip(res.kf_index, poses):
            kfs[int(i)].T_map_cam = T
        alive = self.points.alive[res.point_ids]
        self.points.xyz[res.point_ids[alive]] = res.xyz[alive]
        # keyframes inserted while the worker ran were tracked against the uncorrected map: carry
        # them, and the points they created, along with the newest keyframe of the window
        newest = int(np.argmax(res.kf_index))
        anchor = int(res.kf_index[newest])
        corr_new = orthonormalize(poses[newest] @ inv(old[newest]))
        later = kfs[anchor + 1 :]
        for f in later:
            f.T_map_cam = orthonormalize(corr_new @ f.T_map_cam)
        if later:
            n = self.points.n
            made_later = np.flatnonzero(self.points.first_kf[:n] > anchor)
            self.points.xyz[made_later] = transform(corr_new, self.points.xyz[made_later])
        # keep the live pose consistent with its reference keyframe's correction
        if self._ref_kf is not None and self._last_T is not None:
            hit = np.flatnonzero(res.kf_index == self._ref_kf.index)
            if len(hit):
                corr = orthonormalize(poses[hit[0]] @ inv(old[hit[0]]))
            elif self._ref_kf.index > anchor:
                corr = corr_new
            else:
                corr = np.eye(4)
            self._last_T = orthonormalize(corr @ self._last_T)

    # ------------------------------------------------------------------ loop closure

    def _close_loop(self, kf: Keyframe, in_view: np.ndarray) -> bool:
        """Look for an old place ``kf`` sees again; True when the map was corrected (``loop``).

        ``in_view``: ids of the map points the frame's predicted view contained.
        """
        p = self.params
        if not p.loop_closure or kf.index - self._last_loop_kf < p.loop_cooldown_kf:
            return False
        path = np.asarray(self._kf_path)
        missed = in_view[~np.isin(in_view, kf.point_ids)]
        first = self.points.first_kf[missed]
        for old in loop.candidates(self.keyframes, kf, path, p, first):
            driven = float(path[kf.index] - path[old.index])
            m = loop.match_keyframe(
                kf,
                old,
                self.keyframes,
                self.points,
                self.cam,
                self.K.K(),
                (self.K.width, self.K.height),
                self._sigma,
                driven,
                p,
            )
            self.stats["loop_tries"] += 1
            if m is None:
                continue
            self.stats["loop_matches"] += 1
            if not loop.worth_correcting(kf.T_map_cam, m.T_map_cam, p):
                # consistent already, within what tracking and local BA settle themselves
                self.stats["loop_consistent"] += 1
                self._loop_pending = None
                return False
            # a correction is taken when the next keyframes measure the same one (ORB-SLAM's
            # consistency check): a lone aliased match does not bend the map
            C = m.T_map_cam @ inv(kf.T_map_cam)
            pending, self._loop_pending = self._loop_pending, (kf.index, C)
            if pending is None or kf.index - pending[0] > p.loop_confirm_within_kf:
                return False
            d_t, d_r = pose_delta(pending[1], C)
            if d_t > p.loop_confirm_m or d_r > p.loop_confirm_rad:
                return False
            self._correct_map(m, kf)
            self._link(kf, m)
            self._last_loop_kf = kf.index
            self._loop_pending = None
            self.stats["loops"] += 1
            return True
        return False

    def _compass_check(self, kf: Keyframe, depth_m: np.ndarray) -> bool:
        """Yaw drift of ``kf`` from the walls it sees (``compass``); True when corrected."""
        p = self.params
        yaws = compass.wall_directions(depth_m, self.K, kf.T_map_cam[:3, :3], p.compass_patch_px)
        if self._compass_ref is None:
            self._compass_ref = compass.reference_direction(yaws, p.compass_min_support)
            self._compass_anchor = kf.index
            return False
        m = compass.wall_offset(
            yaws, self._compass_ref, p.compass_max_offset_rad, min_support=p.compass_min_support
        )
        if m is None:
            return False
        off = m[0]
        self.stats["compass_fixes"] += 1
        if abs(off) < p.compass_min_correction_rad:
            self._compass_anchor, self._compass_pending = kf.index, None
            return False
        pending, self._compass_pending = self._compass_pending, (kf.index, off)
        if (
            pending is None
            or kf.index - pending[0] > p.loop_confirm_within_kf
            or abs(pending[1] - off) > p.compass_confirm_rad
        ):
            return False
        anchor = self.keyframes.frames[self._compass_anchor]
        # the measurement: kf turned back by the offset about the anchor; its position is left
        # free in the graph (huge sigma), the chain edges place it
        Rz = so3_exp(np.array([0.0, 0.0, -off]))
        T_meas = kf.T_map_cam.copy()
        T_meas[:3, :3] = Rz @ kf.T_map_cam[:3, :3]
        a = anchor.T_map_cam[:3, 3]
        T_meas[:3, 3] = a + Rz @ (kf.T_map_cam[:3, 3] - a)
        match = loop.LoopMatch(anchor, T_meas, np.zeros(0, np.int64), np.zeros(0, np.int64))
        turn = None
        if p.compass_turn_sigma is not None:
            turn = (p.compass_chain_sigma_rad, p.compass_turn_sigma)
        self._correct_map(match, kf, (p.compass_sigma_rad, 10.0), turn)
        self._compass_anchor, self._compass_pending = kf.index, None
        self.stats["compass_corrections"] += 1
        return True

    def _correct_map(
        self,
        match: loop.LoopMatch,
        kf: Keyframe,
        edge_sigmas: tuple[float, float] | None = None,
        turn_sigma: tuple[float, float] | None = None,
    ) -> None:
        """Solve the pose graph with ``match``'s edge (a loop closure, or a compass yaw
        measurement with its own sigmas, see ``loop.loop_edges``) and move keyframes and points
        with it."""
        # a BA in flight was solved on the uncorrected poses: apply it first
        self._apply_ba(self._ba.poll(wait=True))
        poses = loop.correct(self.keyframes, match, kf, self.params, edge_sigmas, turn_sigma)
        self._apply_correction(poses)

    def _apply_correction(self, poses: dict[int, np.ndarray]) -> None:
        """New keyframe poses; every point moves with the keyframe that created it."""
        kfs = self.keyframes.frames
        corr = np.tile(np.eye(4), (len(kfs), 1, 1))
        for k, T in poses.items():
            T = orthonormalize(T)
            corr[k] = T @ inv(kfs[k].T_map_cam)
            kfs[k].T_map_cam = T
        self._corrections = {k: corr[k].copy() for k in poses}
        n = self.points.n
        rows = np.flatnonzero(self.points.first_kf[:n] >= min(poses))
        C = corr[self.points.first_kf[rows]]
        xyz = self.points.xyz[rows]
        self.points.xyz[rows] = np.einsum("nij,nj->ni", C[:, :3, :3], xyz) + C[:, :3, 3]
        vd = self.points.view_dir[rows]
        self.points.view_dir[rows] = np.einsum("nij,nj->ni", C[:, :3, :3], vd)
        if self._ref_kf is not None and self._last_T is not None:
            self._last_T = orthonormalize(corr[self._ref_kf.index] @ self._last_T)

    def _link(self, kf: Keyframe, m: loop.LoopMatch) -> None:
        """``kf``'s matched keypoints take the old points; the copies it made of them die."""
        pts = self.points
        fresh = ~np.isin(m.pid, kf.point_ids)
        kp, pid = m.kp[fresh], m.pid[fresh]
        cur = kf.point_ids[kp]
        dup = cur[(cur >= 0) & (cur != pid)]
        dup = dup[pts.alive[dup]]
        if len(dup):
            pts.alive[dup] = False
            self._culled.append(dup)
        kf.point_ids[kp] = pid
        pts.n_obs[pid] += 1
        kf.covis[m.old.index] += len(pid)
        m.old.covis[kf.index] += len(pid)

    def _result(
        self,
        t: float,
        state: TrackingState,
        T: np.ndarray | None,
        feats: Features,
        obs: tuple[np.ndarray, np.ndarray] | None,
        is_kf: bool,
        map_corrected: bool = False,
        correction: str = "",
    ) -> TrackResult:
        if obs is None:
            kp, pid = np.zeros(0, np.int64), np.zeros(0, np.int64)
        else:
            kp, pid = obs
        image_uv = feats.uv if feats.image_uv is None else feats.image_uv
        corrections = None
        if map_corrected:
            corrections, self._corrections = self._corrections, None
        return TrackResult(
            t=t,
            state=state,
            T_map_cam=None if T is None else T.copy(),
            point_ids=pid.astype(np.int64),
            pixels=image_uv[kp].astype(np.float32).reshape(-1, 2),  # where labels are read
            xyz=self.points.xyz[pid].copy().reshape(-1, 3),
            is_keyframe=is_kf,
            n_inliers=len(pid),
            map_corrected=map_corrected,
            correction=correction if map_corrected else "",
            keyframe=-1 if self._ref_kf is None or T is None else self._ref_kf.index,
            keyframe_corrections=corrections,
        )


def _shift_px(cam: Camera, xyz_map: np.ndarray, T_a: np.ndarray, T_b: np.ndarray) -> float:
    """The farthest any of the points ``xyz_map`` (N, 3) moves in the image (pixels) from camera
    pose ``T_a`` (T_map_cam) to ``T_b``; inf when one is behind either camera, 0 for none."""
    uv = []
    for T in (T_a, T_b):
        pc = transform(inv(T), xyz_map)
        if len(pc) and pc[:, 2].min() <= 1e-3:
            return float("inf")
        uv.append(np.stack([cam.fx * pc[:, 0], cam.fy * pc[:, 1]], axis=1) / pc[:, 2:3])
    if not len(xyz_map):
        return 0.0
    return float(np.sqrt(((uv[0] - uv[1]) ** 2).sum(axis=1).max()))


def _gtsam_order(info: np.ndarray) -> np.ndarray:
    """A 6x6 information over (translation, rotation) in gtsam's Pose3 order (rotation first)."""
    return np.block([[info[3:, 3:], info[3:, :3]], [info[:3, 3:], info[:3, :3]]])
