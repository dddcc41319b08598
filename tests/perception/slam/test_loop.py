"""Loop closure on the rendered room: a drift injected by a blackout with slipping odometry."""

import numpy as np
import pytest

from core.camera import CameraIntrinsics, RgbdFrame
from perception.slam import Slam, SlamParams, TrackingState
from perception.slam.geometry import pose_delta
from perception.slam.testing import render
from robots.port import Pose2D
from robots.spec import TurtleBot3Spec

K = CameraIntrinsics.from_hfov(320, 240, np.deg2rad(60.0))
T_BASE_CAM = TurtleBot3Spec.burger().camera.T_base_cam()


def circle(s: float) -> Pose2D:
    """A robot driving a 1.2 m circle round (-1.2, -0.3) at 0.3 m/s, facing along it."""
    a = 0.25 * s
    return Pose2D(-1.2 + 1.2 * np.cos(a), -0.3 + 1.2 * np.sin(a), a + np.pi / 2)


def drive(params: SlamParams, seconds: float, dark: tuple[float, float], slip_m: float):
    """Track the circle at 10 Hz; while dark the odometry slips ``slip_m`` sideways for good."""
    slam = Slam(K, params, T_base_cam=T_BASE_CAM)
    start = circle(0.0).T()
    black = np.zeros((K.height, K.width, 3), np.uint8)
    zero = np.zeros((K.height, K.width), np.float32)
    errs, corrected = [], []
    for i in range(int(seconds * 10)):
        t = 0.1 * i
        true = circle(t)
        T_true = np.linalg.inv(start) @ true.T() @ T_BASE_CAM
        odo = np.linalg.inv(start) @ true.T()
        if t >= dark[0]:
            share = min(1.0, (t - dark[0]) / (dark[1] - dark[0]))
            odo = odo.copy()
            odo[1, 3] += share * slip_m
        odom = Pose2D(odo[0, 3], odo[1, 3], float(np.arctan2(odo[1, 0], odo[0, 0])))
        if dark[0] <= t < dark[1]:
            r = slam.track(RgbdFrame(t, black, zero, K), odom)
        else:
            r = slam.track(render(start @ T_true, K, t), odom)
        corrected.append(r.map_corrected)
        if r.state is TrackingState.OK:
            errs.append((t, pose_delta(T_true, r.T_map_cam)[0]))
    slam.close()
    return slam, np.array(errs), corrected


def test_loop_closure_removes_a_drift_when_the_robot_comes_back():
    seconds, dark, slip = 34.0, (6.0, 10.0), 0.25
    ref, e_off, _ = drive(SlamParams(ba_async=False, loop_closure=False), seconds, dark, slip)
    slam, e_on, corrected = drive(SlamParams(ba_async=False), seconds, dark, slip)
    assert ref.stats["reanchored"] >= 1  # the blackout did make the map jump by the slip
    after = e_off[:, 0] > dark[1] + 1.0
    assert np.median(e_off[after, 1]) > 0.15  # without loop closure the slip stays
    assert slam.stats["loops"] >= 1 and any(corrected)
    end = e_on[:, 0] > seconds - 3.0
    assert np.max(e_on[end, 1]) < 0.05, np.max(e_on[end, 1])


def _pose(x: float, y: float, yaw: float) -> np.ndarray:
    return Pose2D(x, y, yaw).T()


def test_pose_graph_spreads_a_loop_error_over_the_chain_and_keeps_the_fixed_node():
    from perception.slam.posegraph import Edge, optimise, relative

    # a square of 8 keyframes 1 m apart; the estimate drifted 0.4 m sideways at the end
    truth = [_pose(float(i), 0.0, 0.0) for i in range(8)]
    est = {i: _pose(float(i), 0.4 * i / 7, 0.0) for i in range(8)}
    edges = [Edge(i, i + 1, relative(est[i], est[i + 1]), 0.01, 0.02) for i in range(7)]
    edges.append(Edge(0, 7, relative(truth[0], truth[7]), 0.002, 0.005))  # the loop measured it
    out = optimise(est, edges, fixed={0})
    assert np.allclose(out[0], est[0])
    err = [abs(out[i][1, 3] - truth[i][1, 3]) for i in range(8)]
    assert err[7] < 0.01, err  # the loop end lands where the loop match put it
    # and the rest of the chain bends with it instead of breaking at the end (it was 0.4 m off)
    assert max(err) < 0.05 and np.mean(err) < 0.03, err
    with pytest.raises(ValueError, match="fixed"):
        optimise(est, edges, fixed=set())
    with pytest.raises(ValueError, match="edge"):
        optimise(est, [Edge(0, 9, np.eye(4), 0.01, 0.01)], fixed={0})


@pytest.mark.parametrize(
    "dx, dyaw_deg, dz, path_m, ok",
    [
        (0.2, 2.0, 0.0, 10.0, True),  # a few per cent of the path: drift
        (0.2, 2.0, 0.0, 0.0, True),  # within the minimum radius
        (0.6, 0.0, 0.0, 5.0, False),  # 0.6 m after 5 m driven: not drift
        (4.0, 0.0, 0.0, 500.0, False),  # a whole texture tile away: an alias, whatever the path
        (0.1, 30.0, 0.0, 50.0, False),  # a yaw jump of 30 degrees
        (0.1, 0.0, 0.3, 50.0, False),  # the floor does not move up
    ],
)
def test_loop_corrections_drift_could_not_make_are_rejected(dx, dyaw_deg, dz, path_m, ok):
    from perception.slam.loop import plausible

    T_est = _pose(1.0, 2.0, 0.3) @ T_BASE_CAM
    C = _pose(dx, 0.0, np.deg2rad(dyaw_deg))
    C[2, 3] = dz
    assert plausible(T_est, C @ T_est, path_m, SlamParams()) is ok


def _turn_then_drive(delta: float) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """True and estimated camera poses of a robot driving 2 m east, turning 90 degrees on the
    spot and driving 2 m north; the estimate's heading slipped by ``delta`` during the turn
    (after it, every pose is turned by ``delta`` about the turning point)."""
    truth, est = [], []
    path = [(0.5 * i, 0.0, 0.0, 0.0) for i in range(5)]  # x, y, yaw, share of the slip
    path += [(2.0, 0.0, a, a / (np.pi / 2)) for a in np.linspace(np.pi / 6, np.pi / 2, 3)]
    path += [(2.0, 0.5 * i, np.pi / 2, 1.0) for i in range(1, 5)]
    for x, y, yaw, share in path:
        truth.append(_pose(x, y, yaw) @ T_BASE_CAM)
        d = delta * share
        c, s = np.cos(d), np.sin(d)
        ex, ey = 2.0 + c * (x - 2.0) - s * y, s * (x - 2.0) + c * y
        est.append(_pose(ex, ey, yaw + d) @ T_BASE_CAM)
    return truth, est


def test_a_compass_yaw_correction_turns_the_path_where_it_turned():
    from perception.slam import loop
    from perception.slam.mapstore import Keyframe, KeyframeStore

    truth, est = _turn_then_drive(np.radians(2.0))
    store = KeyframeStore()
    for i, T in enumerate(est):
        kf = Keyframe(i, float(i), T.copy(), None, np.zeros(0, np.int64))  # type: ignore[arg-type]
        if i:
            kf.covis[i - 1] = 100
            store.frames[i - 1].covis[i] = 100
        store.frames.append(kf)
    newest = store.frames[-1]
    # the compass: the newest keyframe's heading is the true one; its position is left free
    T_meas = est[-1].copy()
    T_meas[:3, :3] = truth[-1][:3, :3]
    match = loop.LoopMatch(store.frames[0], T_meas, np.zeros(0, np.int64), np.zeros(0, np.int64))
    p = SlamParams()
    sigmas = (p.compass_sigma_rad, 10.0)
    turned = loop.correct(store, match, newest, p, sigmas, (p.compass_chain_sigma_rad, 0.05))
    even = loop.correct(store, match, newest, p, sigmas)

    def position_errors(poses: dict[int, np.ndarray]) -> np.ndarray:
        return np.array([np.linalg.norm(poses[i][:2, 3] - truth[i][:2, 3]) for i in poses])

    before = np.array([np.linalg.norm(e[:2, 3] - t[:2, 3]) for e, t in zip(est, truth)])
    assert before.max() > 0.06  # 2 deg over the 2 m after the turn
    # the turn took the correction: the leg after it is swung back onto the truth
    assert position_errors(turned).max() < 0.01, position_errors(turned)
    assert pose_delta(turned[len(est) - 1], truth[-1])[1] < np.radians(0.2)
    # spread evenly over the chain instead, the correction bends the straight legs and leaves
    # the end centimetres off
    assert position_errors(even).max() > 3 * position_errors(turned).max()
