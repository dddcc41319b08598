"""DWA local planner, vectorised: every (v, w) sample of the dynamic window is rolled out at once.

Critics follow the TurtleBot3 DWB configuration (``nav2_params.yaml``): obstacle cost along the
trajectory, path distance and alignment, goal distance and alignment, oscillation. Distances are
in costmap cells, as DWB scores them, so DWB's scales carry over.

Collisions: every rollout keeps the robot's circle (``KinematicLimits.radius_m`` plus a margin)
clear, and with a ``Footprint`` also the real polygon at each rollout pose: the Waffle Pi's back
reaches 0.205 m behind the wheel axis and its corners 0.257 m from it, outside the 0.15 m circle
Nav2 plans with, so an arc that swings the back into a column face is refused.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.geometry import wrap_angle
from mapping.grid import OccupancyGrid
from navigation.footprint import Footprint, footprint_collides
from navigation.limits import KinematicLimits


@dataclass(frozen=True)
class DwaParams:
    """Sampling and critic weights (defaults: TurtleBot3 DWB)."""

    v_samples: int = 20
    """Linear velocity samples (DWB ``vx_samples``)."""
    w_samples: int = 40
    """Angular velocity samples (DWB ``vtheta_samples``)."""
    sim_time_s: float = 1.5
    """Rollout horizon (DWB ``sim_time``)."""
    sim_step_s: float = 0.1
    """Time between rollout poses that are checked against the grid."""
    control_period_s: float = 0.1
    """Period the dynamic window is computed for (velocity reachable within one cycle)."""
    path_dist_scale: float = 32.0
    """DWB PathDist.scale: distance of the rollout's end from the path."""
    goal_dist_scale: float = 24.0
    """DWB GoalDist.scale: distance of the rollout's end from the local goal."""
    path_align_scale: float = 32.0
    """DWB PathAlign.scale: distance of the forward point from the path."""
    goal_align_scale: float = 24.0
    """DWB GoalAlign.scale: distance of the forward point from the local goal."""
    obstacle_scale: float = 0.02
    """DWB BaseObstacle.scale: sum of grid costs under the rollout."""
    forward_point_m: float = 0.325
    """DWB ``forward_point_distance`` for the alignment critics."""
    align_off_near_goal_m: float = 0.5
    """Alignment critics are off this close to the goal (the forward point would overshoot)."""
    safety_margin_m: float = 0.03
    """Clearance beyond the robot radius a rollout must keep from obstacles."""
    fine_step_m: float = 0.01
    """Spacing of the fine check of escape arcs when the robot already stands inside the margin
    (where the sim_step_s samples alone could cut the corner of an occupied cell)."""
    local_path_m: float = 2.0
    """Length of path ahead of the robot the critics see; its end is the local goal."""
    oscillation_reset_m: float = 0.05
    """DWB Oscillation ``oscillation_reset_dist``: travel that re-allows a turn-direction flip."""
    oscillation_reset_rad: float = 0.2
    """Rotation that re-allows a turn-direction flip."""
    oscillation_penalty: float = 200.0
    """Cost added to rollouts that flip the turning direction too soon."""
    min_turn_radps: float = 0.05
    """Below this |w| a command has no turning direction (for the oscillation critic)."""
    arrival_time: bool = True
    """With an arrival radius (``DwaPlanner.plan``'s ``arrive_radius_m``): a rollout that
    passes within it of the goal is scored where it comes closest (the navigator stops the
    robot there), and every rollout pays for the time it takes to get there (the whole horizon
    when it does not). DWB scores the rollout's end instead: near the goal only the rollouts
    that end on it score well, the ones at v ~ distance / sim_time_s, and the robot creeps up
    to every goal on a 1.5 s exponential. False: DWB's end-point scoring (the baseline)."""


@dataclass(frozen=True)
class DwaResult:
    """One planning step's choice; ``valid`` is False when every rollout collides."""

    v: float
    w: float
    valid: bool
    cost: float
    rollout: np.ndarray
    """(K, 2) poses of the chosen rollout (for display)."""


class DwaPlanner:
    """Dynamic Window Approach with the robot's acceleration limits."""

    def __init__(
        self,
        limits: KinematicLimits,
        params: DwaParams | None = None,
        footprint: Footprint | None = None,
    ) -> None:
        self.limits = limits
        self.params = params or DwaParams()
        self.footprint = footprint
        """The real polygon, checked at every rollout pose where the circle alone cannot
        vouch for it; None: the circle only."""
        self._last_sign = 0
        self._flip_pose: np.ndarray | None = None
        self.last: DwaResult | None = None

    def reset(self) -> None:
        self._last_sign = 0
        self._flip_pose = None

    def window(
        self, vel: tuple[float, float], max_v: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(v_samples,) and (w_samples,) velocities reachable within one control period, the
        forward speed also at most ``max_v`` (m/s; None: the robot's limit)."""
        lim, p = self.limits, self.params
        v0, w0 = float(vel[0]), float(vel[1])
        dv, dw = lim.acc_v * p.control_period_s, lim.acc_w * p.control_period_s
        top = lim.max_v if max_v is None else max(min(float(max_v), lim.max_v), lim.min_v)
        v_lo, v_hi = max(lim.min_v, v0 - dv), min(top, v0 + dv)
        if v_lo > v_hi:  # current speed above the limits: decelerate as hard as allowed
            v_lo = v_hi = min(max(v0 - dv, lim.min_v), top)
        w_lo, w_hi = max(-lim.max_w, w0 - dw), min(lim.max_w, w0 + dw)
        if w_lo > w_hi:
            w_lo = w_hi = float(np.clip(w0, -lim.max_w, lim.max_w))
        vs = np.linspace(v_lo, v_hi, p.v_samples)
        ws = np.linspace(w_lo, w_hi, p.w_samples)
        if w_lo < 0.0 < w_hi:  # always offer driving straight
            ws[np.argmin(np.abs(ws))] = 0.0
        return vs, ws

    def rollouts(
        self, pose: tuple[float, float, float], vs: np.ndarray, ws: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Constant-velocity arcs: (S,) v, (S,) w and (S, K, 3) poses at sim_step_s intervals."""
        p = self.params
        v, w = (a.ravel() for a in np.meshgrid(vs, ws, indexing="ij"))
        t = np.arange(1, int(round(p.sim_time_s / p.sim_step_s)) + 1) * p.sim_step_s
        return v, w, _arcs(pose, v, w, t)

    def step(
        self,
        pose: tuple[float, float, float],
        vel: tuple[float, float],
        path: np.ndarray,
        goal: tuple[float, float, float],
        grid: OccupancyGrid,
    ) -> tuple[float, float]:
        """Best (v, w) for following ``path`` (M, 2) towards ``goal``; (0, 0) if all collide."""
        r = self.plan(pose, vel, path, goal, grid)
        return r.v, r.w

    def plan(
        self,
        pose: tuple[float, float, float],
        vel: tuple[float, float],
        path: np.ndarray,
        goal: tuple[float, float, float],
        grid: OccupancyGrid,
        require_motion: bool = False,
        arrive_radius_m: float = 0.0,
        max_v: float | None = None,
    ) -> DwaResult:
        """Score every rollout; return the best one (see ``step``). ``require_motion``: only
        rollouts that drive (v > 0) count (invalid when none of them is free).
        ``arrive_radius_m``: within this distance of ``goal`` the robot counts as arrived (the
        caller stops it there; see ``DwaParams.arrival_time``; 0: off). ``max_v``: a lower
        speed limit for this step (m/s; the caller's braking or turning cap), so that the
        chosen (v, w) is an arc the robot really drives."""
        p, lim = self.params, self.limits
        pose_a = np.asarray(pose, dtype=float)
        vs, ws = self.window(vel, max_v)
        v, w, traj = self.rollouts((pose_a[0], pose_a[1], pose_a[2]), vs, ws)
        s, k = traj.shape[:2]
        xy = traj[..., :2]

        # obstacles: reject rollouts that come closer than radius + margin
        need = lim.radius_m + p.safety_margin_m
        goal_clear = float(grid.clearance_at(np.asarray(goal[:2], dtype=float)))
        if goal_clear < need:  # a goal closer to an obstacle than the margin: relax it there
            need = max(lim.radius_m, goal_clear - 1e-3)
        clear_now = float(grid.clearance_at(pose_a[:2]))
        clear = grid.clearance_at(xy).reshape(s, k)
        min_clear = clear.min(axis=1)
        collide = min_clear < need
        if clear_now < need:
            # already too close: turning in place (a disc sweeps nothing new) or moves that end
            # farther out without getting closer on the way are still admissible
            escapes = (min_clear >= clear_now - 1e-6) & (clear[:, -1] > clear_now + 1e-6)
            collide &= ~(escapes | (v == 0.0))
            # in there the sparse samples can cut an obstacle's corner between two of them:
            # sample the moving candidates' arcs finely and keep every sample more than half a
            # spacing from lethal cells, so that nothing between two samples touches one
            moving = np.flatnonzero(~collide & (v != 0.0))
            if len(moving):
                n_fine = int(np.ceil(p.sim_time_s * lim.max_v / p.fine_step_m))
                t_fine = np.linspace(0.0, p.sim_time_s, n_fine + 1)
                fine = _arcs((pose_a[0], pose_a[1], pose_a[2]), v[moving], w[moving], t_fine)
                fxy = fine[..., :2].reshape(-1, 2)
                gap = np.full(len(fxy), np.inf)
                near = grid.clearance_at(fxy) < grid.resolution_m  # only cells next to lethal
                gap[near] = grid.lethal_distance_at(fxy[near])
                spacing = np.abs(v[moving]) * (t_fine[1] - t_fine[0])
                hits = gap.reshape(len(moving), -1) <= 0.5 * spacing[:, None] + 1e-9
                collide[moving[hits.any(axis=1)]] = True
        if self.footprint is not None:
            collide |= self._polygon_hits(grid, pose_a, traj, clear)
        costs = grid.cost_at(xy).reshape(s, k).astype(np.float64)
        goal_xy = np.asarray(goal[:2], dtype=float)
        end = traj[:, -1, :]
        arrive = p.arrival_time and arrive_radius_m > 0.0
        if arrive:
            # a rollout through the goal's arrival circle ends there: the robot stops on it
            t_end, end, arrived = _arrival(pose_a, traj, goal_xy, arrive_radius_m, p.sim_step_s)
            beyond = np.arange(1, k + 1)[None, :] * p.sim_step_s > t_end[:, None] + p.sim_step_s
            costs[beyond & arrived[:, None]] = 0.0
        score = p.obstacle_scale * costs.sum(axis=1)

        # path and goal critics, in cells
        res = grid.resolution_m
        local = _local_path(path, pose_a[:2], p.local_path_m)
        local_goal = local[-1]
        fwd = end[:, :2] + p.forward_point_m * np.stack([np.cos(end[:, 2]), np.sin(end[:, 2])], 1)
        d_path = _dist_to_polyline(end[:, :2], local) / res
        d_goal = np.hypot(*(end[:, :2] - local_goal).T) / res
        score += p.path_dist_scale * d_path + p.goal_dist_scale * d_goal
        if arrive:
            # a second later costs what a second at top speed gains on the goal critic: a fast
            # rollout that arrives beats a slow one that ends on the goal at the horizon
            score += p.goal_dist_scale * lim.max_v / res * t_end
        if np.hypot(*(pose_a[:2] - goal_xy)) > p.align_off_near_goal_m:
            a_path = _dist_to_polyline(fwd, local) / res
            a_goal = np.hypot(*(fwd - local_goal).T) / res
            score += p.path_align_scale * a_path + p.goal_align_scale * a_goal

        # oscillation: no flip of the turning direction until the robot has moved or turned enough
        sign = np.where(np.abs(w) < p.min_turn_radps, 0, np.sign(w)).astype(int)
        if self._last_sign != 0 and self._flip_pose is not None:
            moved = np.hypot(*(pose_a[:2] - self._flip_pose[:2]))
            turned = abs(wrap_angle(pose_a[2] - self._flip_pose[2]))
            if moved < p.oscillation_reset_m and turned < p.oscillation_reset_rad:
                score = score + p.oscillation_penalty * (sign == -self._last_sign)

        if require_motion:
            collide = collide | (v <= 0.0)
        score = np.where(collide, np.inf, score)
        best = int(np.argmin(score))
        if not np.isfinite(score[best]):
            result = DwaResult(0.0, 0.0, False, float("inf"), xy[0])
        else:
            result = DwaResult(float(v[best]), float(w[best]), True, float(score[best]), xy[best])
            if sign[best] != 0 and sign[best] != self._last_sign:
                self._last_sign = int(sign[best])
                self._flip_pose = pose_a.copy()
        self.last = result
        return result

    def _polygon_hits(
        self, grid: OccupancyGrid, pose: np.ndarray, traj: np.ndarray, clear: np.ndarray
    ) -> np.ndarray:
        """(S,) rollouts whose polygon covers an occupied cell at one of their poses. Only poses
        closer to an obstacle than the polygon's circumscribed radius are checked (farther out
        nothing of it can touch one). When the polygon already touches one where the robot
        stands (map noise at its back, a box drawn a little large), the check is left to the
        circle: refusing every move there would leave the robot standing until the progress
        checker fires, and moving is what gets it out."""
        assert self.footprint is not None
        s, k = clear.shape
        hits = np.zeros(s, dtype=bool)
        reach = self.footprint.circumscribed_radius_m + grid.resolution_m
        if bool(footprint_collides(grid, pose, self.footprint)[0]):
            return hits
        near = clear < reach
        if not near.any():
            return hits
        idx = np.flatnonzero(near.ravel())
        bad = footprint_collides(grid, traj.reshape(-1, 3)[idx], self.footprint)
        hit_rows = idx[bad] // k
        hits[hit_rows] = True
        return hits


def _arcs(
    pose: tuple[float, float, float], v: np.ndarray, w: np.ndarray, t: np.ndarray
) -> np.ndarray:
    """(S, K, 3) poses at times ``t`` (K,) of the constant-velocity arcs (v[i], w[i]) from ``pose``."""
    x0, y0, th0 = pose
    th = th0 + w[:, None] * t[None, :]
    straight = np.abs(w) < 1e-6
    w_safe = np.where(straight, 1.0, w)[:, None]
    x_arc = x0 + v[:, None] / w_safe * (np.sin(th) - np.sin(th0))
    y_arc = y0 - v[:, None] / w_safe * (np.cos(th) - np.cos(th0))
    x_lin = x0 + v[:, None] * t[None, :] * np.cos(th0)
    y_lin = y0 + v[:, None] * t[None, :] * np.sin(th0)
    x = np.where(straight[:, None], x_lin, x_arc)
    y = np.where(straight[:, None], y_lin, y_arc)
    return np.stack([x, y, th], axis=-1)


def _arrival(
    pose: np.ndarray, traj: np.ndarray, goal_xy: np.ndarray, radius_m: float, step_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where each rollout arrives at the goal: (S,) time (s), (S, 3) pose and (S,) whether it
    passes within ``radius_m`` of ``goal_xy``. An arriving rollout's time and pose are those of
    its closest approach (between two samples, linearly interpolated); one that does not arrive
    keeps its end and the whole horizon."""
    s, k = traj.shape[:2]
    poses = np.concatenate([np.broadcast_to(pose, (s, 1, 3)), traj], axis=1)  # (S, K+1, 3)
    a, b = poses[:, :-1, :2], poses[:, 1:, :2]
    ab = b - a
    den = (ab**2).sum(-1)
    u = np.clip(((goal_xy - a) * ab).sum(-1) / np.where(den > 0, den, 1.0), 0.0, 1.0)
    u = np.where(den > 0, u, 0.0)
    closest = a + u[..., None] * ab
    dist = np.hypot(*(closest - goal_xy).transpose(2, 0, 1))  # (S, K)
    j = np.argmin(dist, axis=1)
    rows = np.arange(s)
    arrived = dist[rows, j] <= radius_m
    uj = u[rows, j]
    t = np.where(arrived, (j + uj) * step_s, k * step_s)
    th0, th1 = poses[rows, j, 2], poses[rows, j + 1, 2]
    at = np.concatenate([closest[rows, j], (th0 + uj * (th1 - th0))[:, None]], axis=1)
    end = np.where(arrived[:, None], at, traj[:, -1, :])
    return t, end, arrived


def _local_path(path: np.ndarray, xy: np.ndarray, length_m: float) -> np.ndarray:
    """The part of ``path`` from its point nearest ``xy`` onwards, ``length_m`` long."""
    path = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(path) == 1:
        return path
    i0 = int(np.argmin(np.hypot(*(path - xy).T)))
    rest = path[i0:]
    if len(rest) == 1:
        return rest
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(rest, axis=0).T))])
    n = int(np.searchsorted(s, length_m, side="right"))
    return rest[: max(n, 2)]


def _dist_to_polyline(pts: np.ndarray, line: np.ndarray) -> np.ndarray:
    """(N,) distance of each point to the nearest vertex of a densely sampled polyline (M, 2)
    (the planner's paths are sampled every 5 cm, so this is within 2.5 cm of the true distance)."""
    d2 = (pts**2).sum(1)[:, None] + (line**2).sum(1)[None, :] - 2.0 * pts @ line.T
    return np.sqrt(np.maximum(d2.min(axis=1), 0.0))
