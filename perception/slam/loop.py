"""Loop closure: recognise a place mapped long ago, measure the drift, and spread its correction.

Tracking matches a frame only against map points that project near where they should be; once
the pose has drifted by more than the search window (a few centimetres), a column face seen again
gets fresh points instead of its old ones, and the map holds two copies of it. Loop closure finds
such returns and pulls the map back together (ORB-SLAM's loop closing, simplified for a robot
whose wheel odometry bounds the drift):

1. ``candidates``: old keyframes (``loop_min_gap_kf`` or more keyframes back, not covisible with
   the new one) that made many of the points the new view should contain but did not match, and
   old keyframes whose camera is near the new one's and looks the same way (the search radius
   grows with the distance driven since the old keyframe, as drift does).
2. ``match_keyframe``: the new keyframe's descriptors against the points of the old keyframe and
   its covisible neighbours, EPnP + RANSAC, then a robust refinement: the new keyframe's pose in
   the old map. A match is accepted only with ``loop_min_inliers`` inliers and a correction that
   drift could have made (at most ``loop_max_correction_m`` plus ``loop_drift_per_m`` of the path,
   a few degrees of yaw, almost no roll or pitch). The simulator's textures tile every 4 m, so the
   bound also keeps an aliased match of the floor from being taken for a loop.
3. ``loop_edges`` / ``correct``: a pose graph (``posegraph``) over the keyframes since the old one,
   covisibility and consecutive edges at their current relative poses, the loop edge at the
   measured one, the old keyframe and everything before it fixed.

The tracker then moves every map point with the keyframe that created it, gives the new
keyframe's matched keypoints their old points back (the duplicates are culled) and carries on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from perception.slam.geometry import Camera, inv, pose_delta, refine_pose, rotation_angle
from perception.slam.mapstore import Keyframe, KeyframeStore, MapPoints
from perception.slam.matching import in_frustum, match_descriptors, match_projection, pnp_ransac
from perception.slam.posegraph import Edge, optimise, relative
from perception.slam.types import SlamParams


@dataclass(frozen=True, eq=False)
class LoopMatch:
    """The new keyframe placed in the old map."""

    old: Keyframe
    T_map_cam: np.ndarray
    """(4, 4) the new keyframe's pose measured against the old keyframe's points."""
    kp: np.ndarray
    """(N,) keypoint indices of the new keyframe that matched old points (inliers)."""
    pid: np.ndarray
    """(N,) the old point ids they matched."""


def allowed_correction_m(path_m: float, params: SlamParams) -> float:
    """How far drift can have carried the pose after ``path_m`` metres of driving."""
    return min(
        params.loop_max_correction_m, params.loop_min_radius_m + params.loop_drift_per_m * path_m
    )


def candidates(
    keyframes: KeyframeStore,
    kf: Keyframe,
    path_m: np.ndarray,
    params: SlamParams,
    in_view_first_kf: np.ndarray | None = None,
) -> list[Keyframe]:
    """Old keyframes that may see what ``kf`` sees, the likeliest first.

    ``path_m`` (K,): distance driven up to each keyframe (``path_m[kf.index]`` is the newest's).
    ``in_view_first_kf``: for the map points ``kf``'s view should contain but did not match, the
    keyframe that created each. Old keyframes that made many of them come first (the place is in
    view, the drift hid it: that finds returns from another standpoint too); then old keyframes
    whose camera is near ``kf``'s and looks the same way.
    """
    p = params
    last = kf.index - p.loop_min_gap_kf
    if last < 0:
        return []
    frames = keyframes.frames[: last + 1]
    out: list[int] = []
    if in_view_first_kf is not None and len(in_view_first_kf):
        old = in_view_first_kf[in_view_first_kf <= last]
        counts = np.bincount(old, minlength=last + 1)
        for i in np.argsort(-counts, kind="stable")[: p.loop_candidates]:
            if counts[i] >= p.loop_min_view_points and int(i) not in kf.covis:
                out.append(int(i))
    pos = np.array([f.T_map_cam[:3, 3] for f in frames])
    axes = np.array([f.T_map_cam[:3, 2] for f in frames])
    dist = np.linalg.norm(pos - kf.T_map_cam[:3, 3], axis=1)
    ang = np.arccos(np.clip(axes @ kf.T_map_cam[:3, 2], -1.0, 1.0))
    radius = np.array([allowed_correction_m(path_m[kf.index] - path_m[f.index], p) for f in frames])
    ok = (dist <= radius + p.loop_view_overlap_m) & (ang <= p.loop_max_angle_rad)
    ok &= np.array([f.index not in kf.covis for f in frames])
    sel = np.flatnonzero(ok)
    for i in sel[np.argsort(dist[sel] + 0.5 * ang[sel])]:
        if len(out) >= p.loop_candidates:
            break
        if int(i) not in out:
            out.append(int(i))
    return [frames[i] for i in out[: p.loop_candidates]]


def local_point_ids(
    keyframes: KeyframeStore, old: Keyframe, points: MapPoints, n: int, span: int
) -> np.ndarray:
    """Alive points of ``old`` and of its ``n`` most covisible keyframes within ``span`` keyframes
    of it (not the new keyframe's drifted neighbourhood, should the two be linked already)."""
    near = [i for i, _ in old.covis.most_common() if abs(i - old.index) <= span][:n]
    group = [old] + [keyframes.frames[i] for i in near]
    ids = np.unique(np.concatenate([f.point_ids[f.point_ids >= 0] for f in group]))
    return ids[points.alive[ids]]


def match_keyframe(
    kf: Keyframe,
    old: Keyframe,
    keyframes: KeyframeStore,
    points: MapPoints,
    cam: Camera,
    K: np.ndarray,
    size: tuple[int, int],
    sigma: np.ndarray,
    path_m: float,
    params: SlamParams,
) -> LoopMatch | None:
    """``kf`` located against the map around ``old``; None unless it passes every gate.

    ``K`` is the 3x3 camera matrix, ``size`` the image's (width, height), ``sigma`` the keypoint
    sigma per pyramid level, ``path_m`` the distance driven since ``old``.
    """
    p = params
    ids = local_point_ids(keyframes, old, points, p.loop_neighbours, p.loop_min_gap_kf // 2)
    feats = kf.feats
    if len(ids) < p.loop_min_inliers or len(feats) < p.loop_min_inliers:
        return None
    q, r = match_descriptors(feats, points.desc[ids], p)
    if len(q) < p.reloc_min_inliers:
        return None
    sol = pnp_ransac(points.xyz[ids[r]], feats.uv[q], K, p.reloc_min_inliers)
    if sol is None:
        return None

    def refine(T: np.ndarray, kp: np.ndarray, pid: np.ndarray) -> tuple:
        T, inl = refine_pose(
            T,
            points.xyz[pid],
            feats.uv[kp],
            feats.depth_m[kp],
            sigma[feats.octave[kp]],
            cam,
            p.huber_px,
            p.inlier_chi2,
        )
        return T, kp[inl], pid[inl]

    # guided matching from the PnP pose: every old point that projects into the view
    T_cm = sol[0]
    kp, pid = q[sol[1]], ids[r][sol[1]]
    for radius in (p.wide_radius_px, p.search_radius_px):
        T_cm, kp, pid = refine(T_cm, kp, pid)
        if len(kp) < p.reloc_min_inliers:
            return None
        fr = in_frustum(points, T_cm, cam, size, p, ids=ids)
        more_kp, more_pid = match_projection(fr, feats, points, p, radius)
        if len(more_kp) > len(kp):
            kp, pid = more_kp, more_pid
    T_cm, kp, pid = refine(T_cm, kp, pid)
    # depth must agree too: an aliased texture can fit the pixels of a wrong place
    with_depth = feats.depth_m[kp] > 0
    if int(with_depth.sum()) < p.loop_min_inliers:
        return None
    # and the right place shows most of its points: a wrong pose finds few of those in view
    fr = in_frustum(points, T_cm, cam, size, p, ids=ids)
    if len(kp) < p.loop_min_found_ratio * len(fr.ids):
        return None
    T = inv(T_cm)
    if not plausible(kf.T_map_cam, T, path_m, p):
        return None
    return LoopMatch(old, T, kp, pid)


def plausible(T_est: np.ndarray, T_meas: np.ndarray, path_m: float, params: SlamParams) -> bool:
    """Is the step from the drifted estimate to the loop's measurement one drift could make?

    Both are camera poses (z forward, y down): the robot drives on a floor, so drift turns the
    camera about the map's vertical and barely tilts it.
    """
    d_t, _ = pose_delta(T_est, T_meas)
    C = T_meas @ inv(T_est)  # map-frame correction
    yaw = abs(float(np.arctan2(C[1, 0], C[0, 0])))
    tilt = float(np.arccos(np.clip(C[2, 2], -1.0, 1.0)))
    return bool(
        d_t <= allowed_correction_m(path_m, params)
        and yaw <= params.loop_max_yaw_rad
        and tilt <= params.loop_max_tilt_rad
        and abs(float(C[2, 3])) <= params.loop_max_dz_m
    )


def worth_correcting(T_est: np.ndarray, T_meas: np.ndarray, params: SlamParams) -> bool:
    d_t, d_r = pose_delta(T_est, T_meas)
    return d_t >= params.loop_min_correction_m or d_r >= params.loop_min_correction_rad


def loop_edges(
    keyframes: KeyframeStore,
    match: LoopMatch,
    newest: Keyframe,
    params: SlamParams,
    edge_sigmas: tuple[float, float] | None = None,
    turn_sigma: tuple[float, float] | None = None,
) -> tuple[dict[int, np.ndarray], list[Edge], set[int]]:
    """Nodes, edges and fixed nodes of the correction's pose graph; ``edge_sigmas`` (rotation,
    translation) of the measured edge, default the loop edge's. ``turn_sigma`` (floor, per
    radian): the rotation sigma of the chain and covisibility edges is hypot(floor, per radian x
    the angle the edge turns) instead of the constant chain and covisibility sigmas."""
    p = params

    def rot_sigma(T_rel: np.ndarray, constant: float) -> float:
        if turn_sigma is None:
            return constant
        return float(np.hypot(turn_sigma[0], turn_sigma[1] * rotation_angle(T_rel[:3, :3])))

    lo = match.old.index
    frames = keyframes.frames
    nodes = {f.index: f.T_map_cam for f in frames[lo:]}
    fixed = {lo}
    edges: list[Edge] = []
    seen: set[tuple[int, int]] = set()
    for f in frames[lo:]:
        if f.index + 1 < len(frames):
            # the chain, even where tracking was re-anchored on odometry after a loss: there the
            # two keyframes share no point, the edge is dead reckoning and the loose one
            g = frames[f.index + 1]
            k = 1.0 if g.index in f.covis else p.loop_gap_sigma_factor
            T_fg = relative(f.T_map_cam, g.T_map_cam)
            edges.append(
                Edge(
                    f.index,
                    g.index,
                    T_fg,
                    k * rot_sigma(T_fg, p.loop_chain_sigma_rad),
                    k * p.loop_chain_sigma_m,
                )
            )
            seen.add((f.index, g.index))
        for j, c in f.covis.most_common(p.loop_graph_covis):
            if c < p.loop_graph_min_shared:
                break
            a, b = min(f.index, j), max(f.index, j)
            if (a, b) in seen:
                continue
            seen.add((a, b))
            if a < lo:
                nodes[a] = frames[a].T_map_cam
                fixed.add(a)
            T_ab = relative(frames[a].T_map_cam, frames[b].T_map_cam)
            edges.append(
                Edge(a, b, T_ab, rot_sigma(T_ab, p.loop_covis_sigma_rad), p.loop_covis_sigma_m)
            )
    sr, sm = edge_sigmas or (p.loop_edge_sigma_rad, p.loop_edge_sigma_m)
    edges.append(Edge(lo, newest.index, relative(match.old.T_map_cam, match.T_map_cam), sr, sm))
    return nodes, edges, fixed


def correct(
    keyframes: KeyframeStore,
    match: LoopMatch,
    newest: Keyframe,
    params: SlamParams,
    edge_sigmas: tuple[float, float] | None = None,
    turn_sigma: tuple[float, float] | None = None,
) -> dict[int, np.ndarray]:
    """Corrected ``T_map_cam`` of the keyframes from the old one to the newest (fixed ones too);
    ``edge_sigmas`` and ``turn_sigma`` as in :func:`loop_edges`."""
    nodes, edges, fixed = loop_edges(keyframes, match, newest, params, edge_sigmas, turn_sigma)
    return optimise(nodes, edges, fixed, params.loop_iterations)
