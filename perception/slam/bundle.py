"""Local bundle adjustment with gtsam (Huber kernel), inline or in a worker process.

gtsam holds Python's GIL while it optimises, so a thread would still stall tracking; the worker is a
separate process that receives a self-contained problem (plain arrays) and sends back refined
keyframe poses and point positions, which the tracker applies on a later frame.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np


@dataclass(frozen=True, eq=False)
class BaProblem:
    """A local BA window as plain arrays (picklable)."""

    kf_index: np.ndarray
    """(K,) keyframe indices."""
    poses: np.ndarray
    """(K, 4, 4) T_map_cam initial values."""
    fixed: np.ndarray
    """(K,) bool: held at their value (gauge and the boundary of the window)."""
    point_ids: np.ndarray
    """(P,) map point ids."""
    xyz: np.ndarray
    """(P, 3) initial positions."""
    obs_kf: np.ndarray
    """(O,) row into ``kf_index``."""
    obs_pt: np.ndarray
    """(O,) row into ``point_ids``."""
    obs_uv: np.ndarray
    """(O, 2) measured pixels."""
    obs_ur: np.ndarray
    """(O,) virtual right-image u (nan where the keypoint has no depth)."""
    obs_sigma: np.ndarray
    """(O,) pixel sigma (pyramid scale of the keypoint)."""
    cam: tuple[float, float, float, float, float]
    """fx, fy, cx, cy, bf."""
    iterations: int
    prior_rot_rad: float = 0.005
    """Sigma of the prior holding each optimised pose near its tracked value (rotation)."""
    prior_trans_m: float = 0.01
    """The same for translation."""
    planar_poses: np.ndarray | None = None
    """(K, 4, 4) T_map_cam of each keyframe put on the start floor (``geometry.planar_pose``), or
    None: a soft prior holds the optimised keyframes' height and tilt there (a ground robot)."""
    planar_information: np.ndarray | None = None
    """(6, 6) information of that prior over (rotation, translation) in the camera's axes
    (gtsam's Pose3 tangent order); x, y and yaw carry none."""
    odom_pairs: np.ndarray | None = None
    """(E, 2) rows into ``kf_index``: consecutive keyframes with wheel odometry between them."""
    odom_motion: np.ndarray | None = None
    """(E, 4, 4) the camera's motion from the first to the second by odometry (T_ci_cj)."""
    odom_information: np.ndarray | None = None
    """(E, 6, 6) its information over (rotation, translation) of the second camera's axes."""


@dataclass(frozen=True, eq=False)
class BaResult:
    kf_index: np.ndarray
    poses: np.ndarray
    """(K, 4, 4) refined T_map_cam (fixed ones unchanged)."""
    point_ids: np.ndarray
    xyz: np.ndarray
    error_before: float
    error_after: float


def solve(problem: BaProblem) -> BaResult:
    """Levenberg-Marquardt over the window: stereo factors where depth exists, mono otherwise."""
    import gtsam

    _FIXED = gtsam.noiseModel.Isotropic.Sigma(6, 1e-6)
    _WINDOW = gtsam.noiseModel.Diagonal.Sigmas(
        np.r_[np.full(3, problem.prior_rot_rad), np.full(3, problem.prior_trans_m)]
    )
    planar_noise = None
    if problem.planar_poses is not None and problem.planar_information is not None:
        planar_noise = gtsam.noiseModel.Gaussian.Information(problem.planar_information)
    fx, fy, cx, cy, bf = problem.cam
    K_st = gtsam.Cal3_S2Stereo(fx, fy, 0.0, cx, cy, bf / fx)
    K_mono = gtsam.Cal3_S2(fx, fy, 0.0, cx, cy)
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    X = [gtsam.symbol("x", i) for i in range(len(problem.kf_index))]
    L = [gtsam.symbol("l", j) for j in range(len(problem.point_ids))]
    for i, T in enumerate(problem.poses):
        pose = gtsam.Pose3(T)
        values.insert(X[i], pose)
        if problem.fixed[i]:
            graph.add(gtsam.PriorFactorPose3(X[i], pose, _FIXED))
        else:
            # a weak prior at the tracked pose: a window anchored by few shared points cannot
            # swing about the gauge (rotation, then translation order in gtsam's Pose3 tangent)
            graph.add(gtsam.PriorFactorPose3(X[i], pose, _WINDOW))
            if planar_noise is not None:
                assert problem.planar_poses is not None
                P = gtsam.Pose3(problem.planar_poses[i])
                graph.add(gtsam.PriorFactorPose3(X[i], P, planar_noise))
    if problem.odom_pairs is not None:
        assert problem.odom_motion is not None and problem.odom_information is not None
        for (i, j), D, info in zip(
            problem.odom_pairs, problem.odom_motion, problem.odom_information
        ):
            graph.add(
                gtsam.BetweenFactorPose3(
                    X[int(i)],
                    X[int(j)],
                    gtsam.Pose3(D),
                    gtsam.noiseModel.Gaussian.Information(info),
                )
            )
    for j, p in enumerate(problem.xyz):
        values.insert(L[j], gtsam.Point3(*p))
    noise: dict[tuple[bool, float], Any] = {}
    for o in range(len(problem.obs_kf)):
        i, j = int(problem.obs_kf[o]), int(problem.obs_pt[o])
        s = float(problem.obs_sigma[o])
        u, v = problem.obs_uv[o]
        ur = problem.obs_ur[o]
        stereo = bool(np.isfinite(ur))
        key = (stereo, s)
        if key not in noise:
            dim, k = (3, np.sqrt(7.815)) if stereo else (2, np.sqrt(5.991))
            noise[key] = gtsam.noiseModel.Robust.Create(
                gtsam.noiseModel.mEstimator.Huber.Create(k),
                gtsam.noiseModel.Isotropic.Sigma(dim, s),
            )
        if stereo:
            graph.add(
                gtsam.GenericStereoFactor3D(
                    gtsam.StereoPoint2(float(u), float(ur), float(v)), noise[key], X[i], L[j], K_st
                )
            )
        else:
            graph.add(
                gtsam.GenericProjectionFactorCal3_S2(
                    np.array([u, v], dtype=np.float64), noise[key], X[i], L[j], K_mono
                )
            )
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(problem.iterations)
    params.setRelativeErrorTol(1e-3)
    params.setlambdaUpperBound(1e6)
    # eliminate the points first (the Schur complement of classic BA), then the few poses
    ordering = gtsam.Ordering()
    for sym in L + X:
        ordering.push_back(sym)
    params.setOrdering(ordering)
    before = graph.error(values)
    try:
        out = gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
    except RuntimeError:
        # cheirality or an indeterminate system: keep the map as it was
        return BaResult(
            problem.kf_index, problem.poses, problem.point_ids, problem.xyz, before, before
        )
    poses = np.array([out.atPose3(X[i]).matrix() for i in range(len(X))])
    xyz = np.array([out.atPoint3(L[j]) for j in range(len(L))]).reshape(-1, 3)
    return BaResult(problem.kf_index, poses, problem.point_ids, xyz, before, graph.error(out))


def worker_main(read_fd: int, write_fd: int) -> None:
    """Worker loop: problems in, results out, until the parent closes its end."""
    rx = Connection(read_fd, writable=False)
    tx = Connection(write_fd, readable=False)
    while True:
        try:
            problem = rx.recv()
        except (EOFError, OSError):
            return
        if problem is None:
            return
        try:
            tx.send(solve(problem))
        except OSError:  # the parent has gone
            return


class BaRunner:
    """One local BA at a time, inline or in a worker process.

    The worker is a plain ``python -m perception.slam.ba_worker`` child talking over two pipes, so it
    never re-imports the caller's ``__main__`` (as multiprocessing's spawn would). If it dies,
    BA is switched off (``failed`` is set) and tracking carries on.
    """

    def __init__(self, asynchronous: bool) -> None:
        self.asynchronous = asynchronous
        self._tx: Connection | None = None
        self._rx: Connection | None = None
        self._proc: subprocess.Popen | None = None
        self._busy = False
        self._done: BaResult | None = None
        self._sender: threading.Thread | None = None
        self.failed = False

    @property
    def busy(self) -> bool:
        return self._busy

    def _start(self) -> None:
        p2c_r, p2c_w = os.pipe()
        c2p_r, c2p_w = os.pipe()
        root = str(Path(__file__).resolve().parents[2])
        env = dict(os.environ)
        env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "perception.slam.ba_worker", str(p2c_r), str(c2p_w)],
            pass_fds=(p2c_r, c2p_w),
            env=env,
            stdin=subprocess.DEVNULL,
        )
        os.close(p2c_r)
        os.close(c2p_w)
        self._tx = Connection(p2c_w, readable=False)
        self._rx = Connection(c2p_r, writable=False)

    def submit(self, problem: BaProblem) -> bool:
        """Start a BA; False (nothing done) while one is still running or after a failure."""
        if self._busy or self.failed:
            return False
        if not self.asynchronous:
            self._done = solve(problem)
            return True
        try:
            if self._proc is None:
                self._start()
        except OSError:
            self._fail()
            return False
        # pickling and writing half a megabyte into a pipe can block until the worker reads it:
        # a thread does it (the write releases the GIL), so tracking never waits for it
        self._sender = threading.Thread(target=self._send, args=(problem,), daemon=True)
        self._sender.start()
        self._busy = True
        return True

    def _send(self, problem: BaProblem) -> None:
        try:
            assert self._tx is not None
            self._tx.send(problem)
        except (OSError, AssertionError):
            self.failed = True

    def poll(self, wait: bool = False) -> BaResult | None:
        """The finished result, if any (``wait``: block until the running one ends)."""
        if self._done is not None:
            res, self._done = self._done, None
            return res
        if not self._busy or self._rx is None:
            return None
        if self.failed:
            self._fail()
            return None
        try:
            if not (wait or self._rx.poll()):
                return None
            res = self._rx.recv()
        except Exception:  # a dead worker or a garbled message: BA off, tracking goes on
            self._fail()
            return None
        self._busy = False
        return res

    def _fail(self) -> None:
        self.failed = True
        self.close()

    def close(self) -> None:
        """Stop the worker (it also exits by itself when this process ends)."""
        if self._sender is not None:
            self._sender.join(timeout=5.0)
            self._sender = None
        for conn in (self._tx, self._rx):
            if conn is not None:
                try:
                    conn.close()
                except OSError:
                    pass
        self._tx = self._rx = None
        if self._proc is not None:
            try:
                self._proc.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait(timeout=2.0)
            self._proc = None
        self._busy = False
