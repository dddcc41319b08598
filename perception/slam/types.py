"""What the SLAM gives the mission every frame, and the knobs that tune it."""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np


class TrackingState(enum.Enum):
    """Where the tracker stands after a frame."""

    INITIALISING = "initialising"
    """No map yet (no frame with enough features of valid depth so far)."""
    OK = "ok"
    """Pose estimated against the map; ``T_map_cam`` is set."""
    LOST = "lost"
    """The frame could not be placed in the map; ``T_map_cam`` is None, never a guess."""


@dataclass(frozen=True, eq=False)
class TrackResult:
    """The outcome of one ``Slam.track`` call."""

    t: float
    """Frame timestamp (seconds)."""
    state: TrackingState
    T_map_cam: np.ndarray | None
    """(4, 4) camera optical frame in the map frame; None unless ``state`` is OK."""
    point_ids: np.ndarray
    """(N,) int64 ids of the map points observed in this frame (inliers only)."""
    pixels: np.ndarray
    """(N, 2) float32 (u, v) where they were observed in the image (distorted pixels with a
    distorted camera: where the frame's label image is read)."""
    xyz: np.ndarray
    """(N, 3) float64 their positions in the map frame."""
    is_keyframe: bool
    n_inliers: int
    map_corrected: bool = False
    """A loop closure moved the map in this frame: keyframes, points and the trajectory so far
    (consumers that cache point positions or boxes should refresh them)."""
    correction: str = ""
    """Which correction moved the map: ``"loop"`` (a return to an old place: decimetres, possibly)
    or ``"compass"`` (a yaw drift of a fraction of a degree); empty when ``map_corrected`` is
    False."""
    keyframe: int = -1
    """Index of the keyframe this frame's pose is tracked against (-1: none yet). Whatever a
    consumer places with this frame's pose moves, at a correction, with that keyframe."""
    keyframe_corrections: dict[int, np.ndarray] | None = None
    """With ``map_corrected``: keyframe index -> (4, 4) map-frame transform the correction applied
    to it (new pose = transform @ old pose); keyframes not listed did not move."""


@dataclass(frozen=True)
class SlamParams:
    """Tuning of the RGB-D SLAM; defaults fit a 640x480 camera at 10-30 fps."""

    n_features: int = 1000
    """ORB keypoints kept per frame after grid bucketing."""
    n_detect: int = 1500
    """ORB keypoints detected before bucketing (the strongest per cell are kept)."""
    scale_factor: float = 1.2
    """ORB pyramid scale between levels."""
    n_levels: int = 8
    """ORB pyramid levels."""
    fast_threshold: int = 12
    """FAST corner threshold; low so that weakly textured cells still yield corners."""
    fill_fast_threshold: int | None = None
    """FAST threshold of a second pass over cells with depth but (almost) no keypoints, e.g. plain
    concrete columns next to gravel (None: off; 5 finds column speckles, at ~1.5x the ORB time)."""
    fill_features: int = 300
    """Keypoints the second pass adds at most."""
    grid_cell_px: int = 40
    """Side of the bucketing cells (pixels)."""
    min_depth_share: float = 0.02
    """Below this share of pixels with usable depth, keypoints are detected everywhere."""
    depth_min_m: float = 0.15
    """Nearest valid depth."""
    depth_max_m: float = 8.0
    """Farthest depth used for new map points (the sensor's useful range)."""
    depth_edge_ratio: float = 0.02
    """A keypoint's depth is rejected when its 3x3 neighbourhood bends more than this fraction
    (relative second difference of inverse depth; a plane has none, an edge a lot)."""
    virtual_baseline_m: float = 0.5
    """Baseline of the virtual stereo pair that turns depth into a pixel residual (ORB-SLAM RGB-D);
    wide, so a 1 px disparity sigma means ~z^2/(0.5 fx) of depth, near a Kinect's real noise."""
    search_radius_px: float = 12.0
    """Projection-matching window at pyramid level 0 after a good prediction."""
    wide_radius_px: float = 40.0
    """Window after a poor prediction (previous frame lost or few matches)."""
    tight_pass_max_shift_px: float | None = 2.0
    """After a wheel-odometry prediction (the last frame tracked), tracking matches in the
    tight window alone (half ``search_radius_px``, the window of its second pass) and keeps the
    pose when refining it moved no inlier's projection farther than this (pixels) from the
    prediction's: within a pixel or two, the search window's pass and then the tight one would
    find the same matches at twice the cost. Farther, or without odometry (a hand-held camera's
    constant-velocity guess): both passes. None: always both."""
    max_desc_dist: int = 100
    """Hamming gate of projection matching (of 256 bits; ORB-SLAM's TH_HIGH)."""
    max_desc_dist_pnp: int = 64
    """Hamming gate of descriptor-only matching (relocalisation), where geometry cannot help."""
    refresh_descriptors: bool = True
    """Replace a point's descriptor by its latest inlier observation, so that matching follows
    slow changes of appearance (aliasing, perspective) while the position stays the map's."""
    ratio: float = 0.9
    """Best / second-best descriptor distance ratio among a point's candidates."""
    depth_gate_ratio: float = 0.1
    """A match is rejected when measured and predicted depth differ by more than this fraction."""
    min_inliers: int = 25
    """Fewer inliers than this and the frame is LOST."""
    min_init_points: int = 80
    """Keypoints with valid depth needed to start the map."""
    huber_px: float = 2.45
    """Huber threshold of the pose refinement (sqrt of chi2 5.99 at 1 px sigma)."""
    inlier_chi2: float = 7.815
    """Chi-square gate (3 dof) of an inlier after refinement, in level-scaled pixels squared."""
    max_jump_m: float = 0.5
    """A pose that jumps farther than this from a good prediction is rejected as wrong (a
    relocalisation while the prediction is still good gets a fifth of it)."""
    max_jump_rad: float = 0.35
    """The same for rotation (20 degrees)."""
    kf_max_frames: int = 20
    """A keyframe is due after this many frames once the view has drifted from the last one."""
    kf_min_frames: int = 3
    """Frames between keyframes at least (unless tracking is weak)."""
    kf_tracked_ratio: float = 0.75
    """Insert a keyframe when inliers fall below this share of the reference keyframe's."""
    kf_min_inliers: int = 150
    """Insert a keyframe when inliers fall below this count."""
    kf_translation_m: float = 0.15
    """Insert a keyframe after this much motion from the last one."""
    kf_rotation_rad: float = 0.17
    """Insert a keyframe after this much rotation from the last one."""
    max_new_points: int = 400
    """New map points per keyframe at most."""
    ba_window: int = 6
    """Keyframes optimised by local bundle adjustment (older covisible ones held fixed; < 2: no BA)."""
    ba_iterations: int = 8
    """Levenberg-Marquardt iterations per local bundle adjustment."""
    ba_max_move_m: float = 0.05
    """A BA result moving any keyframe farther than this is discarded."""
    ba_max_turn_rad: float = 0.017
    """A BA result turning any keyframe more than this (1 degree) is discarded."""
    ba_async: bool = True
    """Run local BA in a worker process so it never holds a frame up (False: inline, for tests)."""
    cull_min_found_ratio: float = 0.25
    """Points found in fewer than this share of the frames that should have seen them are culled."""
    cull_min_visible: int = 10
    """Visibility count after which the found ratio is judged."""
    coast_s: float = 1.5
    """While lost, the constant-velocity prediction is extrapolated for this long (seconds)."""
    reanchor_after_s: float | None = 1.0
    """Lost this long with wheel odometry: continue from the odometry's pose with a new keyframe
    (None: stay LOST until relocalised)."""
    motion_compensation: bool = True
    """Bring keypoints and their depths to the frame's timestamp with the camera's velocity
    (``motion``) where the depth image was taken at another instant (``RgbdFrame.depth_t``) or
    the colour camera has a rolling shutter (``rolling_shutter_s``); nothing changes for a
    synchronised global-shutter camera."""
    rolling_shutter_s: float | None = None
    """Readout time (s) of the colour image from its top row to its bottom row (0: global
    shutter). None: the camera's own, which a mission takes from its robot
    (``Robot.camera_readout_s``: 20 ms for the simulator's realistic sensor, 0 for its clean
    render and for a robot that reports none); a ``Slam`` made without it reads None as 0.
    A readout the SLAM does not know about shears every frame of a turning camera and, on a
    robot driving forward, shifts every row off the image centre down (the later rows see the
    floor from nearer, the earlier ones the deck from farther): a pitch-up bias that the map
    turns into a height drift."""
    keypoint_level_fix: bool = True
    """Move keypoints found on coarser pyramid levels to their true full-image position
    (``features.level_zero_uv``; OpenCV's are up to 1.3 px up and left). False: as OpenCV says."""
    odom_prior: bool = True
    """With wheel odometry, the pose refinement also weighs the odometry's prediction (a prior,
    ``odom_sigma_*``): it pins what the view leaves loose, such as the yaw/sideways ambiguity of
    a view of nothing but floor, and is negligible in distance against a well-textured view.

    The defaults are a TurtleBot3's odometry (turtlebot3_node, ``odometry.use_imu: true``): the
    distance from the wheels (slip: a few per cent), the turn from the IMU's gyro (0.01 deg/s
    bias, 0.3 % scale), no sideways motion. With the heading from the wheels instead, loosen the
    yaw to ``odom_sigma_rad=0.005, odom_sigma_yaw_turn=0.05`` (the values before the gyro)."""
    odom_sigma_rad: float = 0.0002
    """Prior sigma of the yaw change between two frames (a gyro's bias and noise over 0.1 s,
    twice over), plus ``odom_sigma_yaw_turn`` of the turn."""
    odom_sigma_turn: float = 0.05
    odom_sigma_yaw_turn: float | None = 0.006
    """The yaw sigma's share of the turn (the gyro's scale error, twice over; None:
    ``odom_sigma_turn``)."""
    odom_sigma_tilt_rad: float = 0.005
    """Prior sigma of the roll and pitch change (the robot drives on a floor)."""
    odom_sigma_m: float = 0.01
    """Prior sigma of the position change, plus ``odom_sigma_turn`` of the distance driven."""
    odom_sigma_sideways_m: float | None = 0.001
    """Prior sigma of the base's sideways motion between two frames (None: ``odom_sigma_m`` plus
    ``odom_sigma_turn`` of the distance, as along). Wheels do not slide sideways: what odometry
    gets wrong is how far the robot went, not whether it went sideways."""
    ba_odometry: bool = True
    """With wheel odometry (and ``odom_prior``), local BA also weighs the odometry between
    consecutive keyframes, with the prior's sigmas over the frames between them."""
    planar_prior: bool = True
    """With ``T_base_cam`` (a ground robot), the camera's height and roll/pitch are held near
    their values on the start floor (absolute, ``planar_sigma_*``), in tracking (with the odometry
    prior) and in local BA; x, y and yaw stay free. Without it only their change from frame to
    frame is weighed, and they drift over a long mission (decimetres of height, degrees of
    tilt), until the floor a few metres ahead is mapped above the floor band, as obstacles. Off
    for a robot on ramps or rough ground (the floor is taken to be level)."""
    planar_sigma_m: float = 0.01
    """Sigma of the camera height about its start value (m)."""
    planar_sigma_tilt_rad: float = 0.005
    """Sigma of roll and pitch about their start values (rad)."""
    reloc_keyframes: int = 8
    """Keyframes tried per relocalisation attempt (nearest to the predicted pose first)."""
    reloc_min_inliers: int = 40
    """PnP inliers needed to accept a relocalisation."""
    loop_closure: bool = True
    """Recognise places mapped long ago and correct the drift with a pose graph (``loop``)."""
    loop_min_gap_kf: int = 40
    """Only keyframes at least this many keyframes older are loop candidates."""
    loop_candidates: int = 2
    """Old keyframes tried per new keyframe (nearest and most aligned first)."""
    loop_min_view_points: int = 30
    """An old keyframe whose points the new view should contain, this many unmatched, is a candidate."""
    loop_neighbours: int = 5
    """The candidate's most covisible keyframes whose points are matched too."""
    loop_max_angle_rad: float = 0.6
    """A candidate looks at most this far (35 degrees) from the new keyframe's direction."""
    loop_view_overlap_m: float = 0.5
    """Added to the search radius: cameras this far apart still see much of the same."""
    loop_min_radius_m: float = 0.25
    """Drift allowed however short the path since the old keyframe."""
    loop_drift_per_m: float = 0.03
    """Drift allowed per metre driven since the old keyframe (a few per cent with odometry)."""
    loop_max_correction_m: float = 1.5
    """Never a larger correction: half the 4 m period of a tiled texture would be an alias."""
    loop_max_yaw_rad: float = 0.26
    """Largest yaw correction (15 degrees)."""
    loop_max_tilt_rad: float = 0.05
    """Largest roll/pitch correction (3 degrees): the robot drives on a floor."""
    loop_max_dz_m: float = 0.1
    """Largest height correction."""
    loop_min_inliers: int = 60
    """Inliers with depth the loop match needs."""
    loop_min_found_ratio: float = 0.3
    """Share of the old points in the matched view that must be inliers."""
    loop_min_correction_m: float = 0.03
    """Smaller corrections are left to tracking and local BA."""
    loop_min_correction_rad: float = 0.009
    """The same for rotation (half a degree)."""
    loop_confirm_within_kf: int = 3
    """A loop correction needs a second match within this many keyframes that agrees with it."""
    loop_confirm_m: float = 0.05
    """How closely the two corrections must agree (translation) ..."""
    loop_confirm_rad: float = 0.017
    """... and rotation (1 degree)."""
    loop_cooldown_kf: int = 10
    """Keyframes after a closure before the next one is looked for."""
    loop_graph_covis: int = 5
    """Covisibility edges per keyframe in the pose graph (the strongest)."""
    loop_graph_min_shared: int = 30
    """Points two keyframes must share to get a covisibility edge."""
    loop_chain_sigma_rad: float = 0.01
    """Sigma of the edges between consecutive keyframes."""
    loop_chain_sigma_m: float = 0.02
    loop_gap_sigma_factor: float = 20.0
    """Consecutive keyframes that share no point (tracking re-anchored on odometry between them)
    get this many times the chain sigmas: the correction goes where the dead reckoning was."""
    loop_covis_sigma_rad: float = 0.01
    """Sigma of the covisibility edges."""
    loop_covis_sigma_m: float = 0.02
    loop_edge_sigma_rad: float = 0.002
    """Sigma of the loop edge (a direct measurement against many points)."""
    loop_edge_sigma_m: float = 0.005
    loop_iterations: int = 30
    """Levenberg-Marquardt iterations of the pose graph."""
    compass: bool = False
    """Structure compass (``compass``): vertical planes of the depth image (column faces, beam
    sides) against the direction their family had at the start, modulo 90 degrees, measure each
    keyframe's yaw drift; a confirmed one is corrected by a pose graph from the last keyframe that
    agreed with the reference. Assumes the walls in view stay in the directions of the start
    (a straight bridge); walls at other angles are ignored, not followed."""
    compass_patch_px: int = 8
    """Depth patch size of a plane sample."""
    compass_max_offset_rad: float = 0.07
    """Walls are compared within this of the reference (4 degrees): the drift it can catch."""
    compass_min_support: int = 30
    """Patches the dominant direction needs (of 1200 at 320x240)."""
    compass_min_correction_rad: float = 0.0015
    """Smaller offsets (0.09 degrees) only move the anchor: the keyframe agrees with the walls.
    (It was 0.005, 0.3 degrees: yaw errors below that stood uncorrected and, over metres driven,
    became centimetres sideways.)"""
    compass_confirm_rad: float = 0.0035
    """A correction needs the next keyframe (within ``loop_confirm_within_kf``) to measure the
    same offset within this (0.2 degrees)."""
    compass_sigma_rad: float = 0.002
    """Sigma of the yaw measurement in the correction's pose graph; its position is left free."""
    compass_turn_sigma: float | None = 0.05
    """In a compass correction's pose graph the rotation sigma of an edge between keyframes
    grows with the angle turned between them: hypot(``compass_chain_sigma_rad``, this x angle).
    Yaw drift comes in turns (a 3 degree burst in one 90 degree turn, benchmarks/slam.py compass),
    so the correction turns the path at its turns and leaves straight legs where they were; a
    constant sigma instead spreads it evenly from the anchor and swings the newest keyframe's
    position about an anchor metres back. None: the loop closure's constant chain sigmas."""
    compass_chain_sigma_rad: float = 0.001
    """Rotation sigma of an edge that did not turn (with ``compass_turn_sigma``)."""

    @staticmethod
    def kinect_v1() -> SlamParams:
        """Settings for a Kinect v1 (the TUM RGB-D fr1/fr2 sequences): its colour camera's
        rolling shutter (``rolling_shutter_s``, 20 ms top to bottom) and a lower trust in its
        depth (``virtual_baseline_m`` 0.1 m: a 1 px sigma is ~z^2/50 m, 2 cm at 1 m), which
        besides its noise (a few millimetres at 1 m) carries the colour-to-depth registration's
        and the unsynchronised pair's errors, centimetres on a fast turn. Both were chosen on the
        fr1/rpy frames (docs/slam.md has the sweep); the fr1/xyz pair is the held-out check."""
        return SlamParams(rolling_shutter_s=0.02, virtual_baseline_m=0.1)
