"""Structure compass: wall directions from depth, their offset from a reference, and the tracker's
yaw-drift correction on a rendered scene."""

from __future__ import annotations

import numpy as np
import pytest

from core.camera import CameraIntrinsics
from perception.slam.compass import fold, reference_direction, wall_directions, wall_offset

K = CameraIntrinsics.from_hfov(320, 240, np.radians(60))
# camera looking along map +x: camera x -> map -y, camera y -> map -z, camera z -> map +x
R_LEVEL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def render_planes(
    planes: list[tuple[np.ndarray, float]], R_map_cam: np.ndarray, cam_z: float = 0.2
):
    """Depth of the nearest of several map-frame planes n.x = d seen from (0, 0, cam_z)."""
    v, u = np.mgrid[0 : K.height, 0 : K.width].astype(float)
    rays_c = np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones_like(u)], axis=-1)
    rays_m = rays_c @ R_map_cam.T
    origin = np.array([0.0, 0.0, cam_z])
    depth = np.full(u.shape, np.inf)
    for n, d in planes:
        denom = rays_m @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (d - origin @ n) / denom  # ray parameter = optical-axis depth (ray z = 1)
        depth = np.where((t > 0) & (t < depth), t, depth)
    return np.where(np.isfinite(depth), depth, 0.0)


def wall(alpha: float, dist: float) -> tuple[np.ndarray, float]:
    """A vertical wall ahead whose normal is turned alpha from -x (folded direction alpha)."""
    n = np.array([np.cos(np.pi + alpha), np.sin(np.pi + alpha), 0.0])
    return n, -dist


FLOOR = (np.array([0.0, 0.0, 1.0]), 0.0)


@pytest.mark.parametrize("alpha_deg", [0.0, 2.5, -17.0, 30.0])
def test_wall_directions_give_the_normal_yaw(alpha_deg: float) -> None:
    alpha = np.radians(alpha_deg)
    depth = render_planes([wall(alpha, 2.0), FLOOR], R_LEVEL)
    yaws = wall_directions(depth, K, R_LEVEL)
    assert yaws.size > 200  # most of the wall's patches; the floor's are horizontal
    err = np.abs(fold(yaws - alpha))
    # patches on the wall are exact; one that also holds a few floor pixels is bent a little
    assert np.percentile(err, 95) < np.radians(0.01) and err.max() < np.radians(0.5)
    ref = reference_direction(yaws)
    assert ref is not None and abs(fold(ref - alpha)) < np.radians(0.05)


def test_floor_alone_gives_no_direction() -> None:
    R = R_LEVEL @ np.array(
        [[1, 0, 0], [0, np.cos(-0.5), -np.sin(-0.5)], [0, np.sin(-0.5), np.cos(-0.5)]]
    )
    depth = render_planes([FLOOR], R)  # camera pitched down at the floor
    assert np.count_nonzero(depth) > 1000
    assert wall_directions(depth, K, R).size == 0


@pytest.mark.parametrize("drift_deg", [0.0, 0.7, -2.5, 3.5])
def test_offset_is_the_yaw_drift(drift_deg: float) -> None:
    """The camera really looks along R_true; the SLAM believes Rz(drift) R_true: the walls come
    out turned by the drift."""
    R_true = rz(np.radians(10.0)) @ R_LEVEL
    depth = render_planes([wall(0.0, 2.5), FLOOR], R_true)
    R_est = rz(np.radians(drift_deg)) @ R_true
    got = wall_offset(wall_directions(depth, K, R_est), reference=0.0)
    assert got is not None
    assert got[0] == pytest.approx(np.radians(drift_deg), abs=np.radians(0.05))


def test_two_wall_directions_near_the_reference_are_refused() -> None:
    """Half the view a wall at 0 degrees, half one at 2.5: which is the bridge? No answer."""
    R = R_LEVEL
    left = render_planes([wall(0.0, 2.0)], R)
    right = render_planes([wall(np.radians(2.5), 2.0)], R)
    depth = left.copy()
    depth[:, K.width // 2 :] = right[:, K.width // 2 :]
    assert wall_offset(wall_directions(depth, K, R), reference=0.0) is None
    # a family far from the reference (30 degrees) is ignored, the one near it is measured
    far = render_planes([wall(np.radians(30.0), 2.0)], R)
    depth = left.copy()
    depth[:, K.width // 3 :] = far[:, K.width // 3 :]
    got = wall_offset(wall_directions(depth, K, R), reference=0.0)
    assert got is not None and abs(got[0]) < np.radians(0.05)


def test_plane_fits_equal_lapacks_eigen_decomposition() -> None:
    from perception.slam.compass import _plane_fits

    rng = np.random.default_rng(1)
    n = 500
    Q = np.linalg.qr(rng.normal(size=(n, 3, 3)))[0]
    spreads = np.stack([rng.uniform(1e-4, 0.05, n), rng.uniform(0.3, 1.0, n), np.ones(n)], 1)
    C = Q @ ((spreads**2 * rng.uniform(1e-4, 1.0, (n, 1)))[:, :, None] * Q.transpose(0, 2, 1))
    evals, normal = _plane_fits(C)
    ref_evals, ref_vecs = np.linalg.eigh(C)
    np.testing.assert_allclose(evals, ref_evals, rtol=0, atol=1e-12 * ref_evals.max())
    cos = np.abs(np.einsum("ij,ij->i", normal, ref_vecs[:, :, 0]))
    assert cos.min() > 1 - 1e-12
    # no plane (all directions alike, or nothing at all): no failure, some unit axis
    ev, nv = _plane_fits(np.stack([np.eye(3), np.zeros((3, 3))]))
    np.testing.assert_allclose(ev, [[1, 1, 1], [0, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(nv, axis=1), 1.0)


def test_degenerate_depth() -> None:
    assert wall_directions(np.zeros((240, 320)), K, R_LEVEL).size == 0
    assert wall_directions(np.full((240, 320), np.nan), K, R_LEVEL).size == 0
    assert wall_directions(np.zeros((4, 4)), K, R_LEVEL).size == 0
    assert reference_direction(np.zeros(0)) is None
    assert wall_offset(np.zeros(0), 0.0) is None


def _drive_with_injected_drift(use_compass: bool, seconds: float = 14.0, inject_t: float = 6.0):
    """The loop test's circle in the rendered room (axis-aligned walls); at ``inject_t`` the map's
    last keyframes are turned 2 degrees about the vertical, as a burst of yaw drift would leave
    them (tracking goes on in the turned map). Returns the tracker and (t, yaw error deg) rows."""
    from perception.slam import Slam, SlamParams, TrackingState
    from perception.slam.metrics import heading_error_deg
    from perception.slam.testing import render
    from robots.port import Pose2D
    from robots.spec import TurtleBot3Spec

    T_base_cam = TurtleBot3Spec.burger().camera.T_base_cam()

    def circle(s: float) -> Pose2D:
        a = 0.25 * s
        return Pose2D(-1.2 + 1.2 * np.cos(a), -0.3 + 1.2 * np.sin(a), a + np.pi / 2)

    params = SlamParams(ba_async=False, loop_closure=False, compass=use_compass)
    slam = Slam(K, params, T_base_cam=T_base_cam)
    start = circle(0.0).T()
    rows = []
    kinds: set[str] = set()
    for i in range(int(seconds * 10)):
        t = 0.1 * i
        true = circle(t)
        T_true = np.linalg.inv(start) @ true.T() @ T_base_cam
        odo = np.linalg.inv(start) @ true.T()
        odom = Pose2D(odo[0, 3], odo[1, 3], float(np.arctan2(odo[1, 0], odo[0, 0])))
        if abs(t - inject_t) < 1e-6:
            kfs = slam.keyframes.frames
            m = len(kfs) - 3
            turn = np.eye(4)
            turn[:3, :3] = rz(np.radians(2.0))
            about = np.eye(4)
            about[:3, 3] = kfs[m].T_map_cam[:3, 3]
            drift = about @ turn @ np.linalg.inv(about)
            # the tracker's own way of moving keyframes with their points (a loop correction's)
            slam._apply_correction({k: drift @ kfs[k].T_map_cam for k in range(m, len(kfs))})
        r = slam.track(render(start @ T_true, K, t), odom)
        if r.map_corrected:
            kinds.add(r.correction)
            # what the correction did to each keyframe, for whatever was placed with them
            moves = r.keyframe_corrections
            assert moves and r.keyframe in moves, (r.keyframe, moves and sorted(moves))
            for C in moves.values():
                assert np.allclose(C[:3, :3] @ C[:3, :3].T, np.eye(3), atol=1e-9)
                assert abs(np.degrees(np.arctan2(C[1, 0], C[0, 0]))) < 3.0
        elif r.state is TrackingState.OK:
            assert r.keyframe_corrections is None and r.keyframe >= 0
        if r.state is TrackingState.OK:
            rows.append((t, float(heading_error_deg(r.T_map_cam, T_true))))
    slam.close()
    return slam, np.array(rows), kinds


def test_tracker_compass_turns_a_yaw_drift_back() -> None:
    off, e_off, kinds_off = _drive_with_injected_drift(False)
    on, e_on, kinds_on = _drive_with_injected_drift(True)
    # the corrections say what they were (the mission counts and reports them as such)
    assert kinds_off == set() and kinds_on == {"compass"}
    late_off = e_off[e_off[:, 0] >= 8.0, 1]
    late_on = e_on[e_on[:, 0] >= 8.0, 1]
    # without the compass the turned map stays turned (tracking follows it, nothing pulls back)
    assert np.median(np.abs(late_off)) > 1.2, late_off
    assert off.stats["compass_corrections"] == 0
    # with it the walls measure the drift and the pose graph takes it out within about a second
    assert on.stats["compass_corrections"] >= 1
    assert np.median(np.abs(late_on)) < 0.3, late_on
    assert np.max(np.abs(late_on)) < 0.7, late_on
    # before the drift the compass changes nothing that matters
    early = e_on[e_on[:, 0] < 5.9, 1]
    assert np.max(np.abs(early)) < 0.3


def test_wall_directions_with_lens_distortion_use_the_undistorted_rays() -> None:
    """A wall seen through a lens with k1 = 0.2: the rays of the distorted pixels (cached per
    camera) give the exact normal; the pinhole's rays would bend the patches off the edges."""
    from dataclasses import replace

    from core.camera import backproject
    from perception.slam import compass

    Kd = replace(K, distortion=(0.2, -0.1, 0.0, 0.0, 0.0))
    v, u = np.mgrid[0 : K.height, 0 : K.width].astype(float)
    rays_m = backproject(u, v, np.ones_like(u), Kd) @ R_LEVEL.T
    n, d = wall(np.radians(12.0), 2.0)
    depth = (d - 0.2 * n[2]) / (rays_m @ n)
    depth = np.where(depth > 0, depth, 0.0)
    yaws = wall_directions(depth, Kd, R_LEVEL)
    err = np.abs(fold(yaws - np.radians(12.0)))
    assert yaws.size > 500 and err.max() < np.radians(0.01)
    bent = np.abs(fold(wall_directions(depth, K, R_LEVEL) - np.radians(12.0)))
    assert bent.max() > np.radians(1.0)
    first = compass._rays(Kd, K.height, K.width)
    assert compass._rays(Kd, K.height, K.width) is first  # undistorted once per camera
