"""Global planner: cost-aware 8-connected shortest paths on the occupancy grid, then smoothing.

The search is Dijkstra from the goal (scipy's compiled ``csgraph.dijkstra``) on a planning grid
``downsample`` times coarser than the costmap, max-pooled so that it never sees an obstacle
thinner than it is. Searching from the goal yields the cost-to-go of every cell, so while the grid
and the goal stay the same a new start costs only the walk along the predecessors: replanning
from a moving robot is nearly free, and a fresh search is only needed when the grid changes.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from mapping.grid import INSCRIBED_COST, LETHAL_COST, MAX_INFLATED_COST, OccupancyGrid

_DIRS = np.array([(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)])


@dataclass(frozen=True)
class PlannerParams:
    """Global planner settings."""

    downsample: int = 2
    """Planning cell = this many costmap cells per side (2 on a 0.05 m grid: 0.10 m)."""
    cost_weight: float = 3.0
    """Edge length is multiplied by ``1 + cost_weight * cost / 252``: paths keep off obstacles."""
    smooth: bool = True
    """Shortcut the cell path where the straight segment is no costlier (string pulling)."""
    smooth_lookahead: int = 60
    """Farthest path vertex a shortcut is tried to, in planning cells."""
    smooth_cost_slack: int = 10
    """A shortcut may pass cells up to this much costlier than the path it replaces."""
    spacing_m: float = 0.05
    """Spacing of the returned path's points."""
    min_clearance_m: float = 0.0
    """Cells closer than this to an obstacle are impassable, on top of the grid's inscribed
    cells (the Navigator sets it to the radius plus the DWA's safety margin, so the global path
    never leads where the local planner refuses to go)."""
    escape_m: float = 0.25
    """Asked to escape (``plan(..., escape=True)``, ``cost_from(..., escape=True)``: what the
    Navigator and the viewpoint choice ask when no search finds a way otherwise), a start
    closer to an obstacle than ``min_clearance_m`` (the robot stands in the band the local
    planner keeps clear: a correction drove it there, or the map grew towards it) may leave
    through cells that are not the obstacle itself, up to this far from it (metres; at least
    ``min_clearance_m``, so that any such start reaches the clearance it needs), as Nav2's
    planners let a start inside the inflation plan out. Without it every goal is ``NO_PATH``
    from there, and no recovery that stays put frees it. 0: never."""
    fine_fallback: bool = True
    """When the pooled planning grid has no path, search again at the costmap's own resolution
    before giving up: max pooling closes every gap whose passable band (the cells at least
    ``min_clearance_m`` from both sides) is narrower than about two planning cells, so a Waffle
    Pi (0.18 m each side) finds no path on 0.10 m cells through a 0.54 m gap between two crates
    (0.50 m on the 5 cm grid) although it fits (0.31 m) and the local planner drives it
    through."""


def _pool_max(cost: np.ndarray, k: int) -> np.ndarray:
    if k == 1:
        return cost
    h, w = cost.shape
    hp, wp = -(-h // k) * k, -(-w // k) * k
    padded = np.full((hp, wp), 255, dtype=cost.dtype)
    padded[:h, :w] = cost
    return padded.reshape(hp // k, k, wp // k, k).max(axis=(1, 3))


def planning_cost(
    grid: OccupancyGrid, params: PlannerParams, escape_from: ArrayLike | None = None
) -> np.ndarray:
    """(Hc, Wc) uint8 cost the search runs on: the grid's cost with cells nearer an obstacle
    than ``min_clearance_m`` made impassable, max-pooled ``downsample`` times coarser.
    ``escape_from``: a start that stands too close (``needs_escape``); the cells within
    ``escape_m`` of it that are not lethal stay passable, at the dearest inflated cost."""
    cost = grid.cost
    if params.min_clearance_m > 0 and grid.clearance_m is not None:
        cost = np.where(grid.clearance_m < params.min_clearance_m, INSCRIBED_COST, cost)
        cost = cost.astype(np.uint8)
    k = max(int(params.downsample), 1)
    pooled = _pool_max(cost, k)
    if escape_from is None:
        return pooled
    # judged on the plain cost, pooled the same way: a planning cell is an escape cell when none
    # of its fine cells is lethal
    lethal = _pool_max(grid.cost, k) >= LETHAL_COST
    hc, wc = pooled.shape
    res_c = grid.resolution_m * k
    ex, ey = (float(c) for c in np.asarray(escape_from, dtype=float)[:2])
    cx = grid.origin_xy[0] + (np.arange(wc) + 0.5) * res_c
    cy = grid.origin_xy[1] + (np.arange(hc) + 0.5) * res_c
    near = np.hypot(cx[None, :] - ex, cy[:, None] - ey)
    reach = max(params.escape_m, params.min_clearance_m) + 0.5 * res_c * np.sqrt(2.0)
    zone = (near <= reach) & ~lethal & (pooled >= INSCRIBED_COST)
    pooled[zone] = MAX_INFLATED_COST
    return pooled


def needs_escape(grid: OccupancyGrid, start_xy: ArrayLike, params: PlannerParams) -> bool:
    """Whether a robot at ``start_xy`` stands closer to an obstacle than the search lets it
    (inside the inscribed radius, or nearer than ``min_clearance_m``): the search then gets
    an escape zone round it (``planning_cost``'s ``escape_from``)."""
    if params.escape_m <= 0:
        return False
    xy = np.asarray(start_xy, dtype=float)[:2]
    if int(grid.cost_at(xy, outside=LETHAL_COST)) >= INSCRIBED_COST:
        return True
    if params.min_clearance_m <= 0 or grid.clearance_m is None:
        return False
    return bool(float(grid.clearance_at(xy)) < params.min_clearance_m)


def _reverse_graph(cost: np.ndarray, weight: float) -> csr_matrix:
    """CSR graph whose row ``n`` lists the moves *into* ``n`` (so Dijkstra from the goal gives
    the cost of reaching the goal from every cell). Moves into lethal cells are left out;
    leaving one is allowed (a robot that starts inside the inflation can still get out).
    Diagonal moves squeezing between two cells of which either is blocked are left out too
    (they would pass through the blocked cell's corner)."""
    h, w = cost.shape
    n = h * w
    c = cost.astype(np.float32).ravel()
    free = c < INSCRIBED_COST
    ii, jj = np.divmod(np.arange(n, dtype=np.int32), w)
    ind = np.empty((n, 8), dtype=np.int32)
    dat = np.empty((n, 8), dtype=np.float32)
    keep = np.empty((n, 8), dtype=bool)
    enter = 1.0 + weight * np.minimum(c, MAX_INFLATED_COST) / MAX_INFLATED_COST
    free2 = free.reshape(h, w)
    for k, (di, dj) in enumerate(_DIRS):
        ni, nj = ii + di, jj + dj
        keep[:, k] = (ni >= 0) & (ni < h) & (nj >= 0) & (nj < w) & free
        if di and dj:  # no corner cutting: a diagonal move needs both cells beside it free
            ci, cj = np.clip(ni, 0, h - 1), np.clip(nj, 0, w - 1)
            keep[:, k] &= free2[ci, jj] & free2[ii, cj]
        ind[:, k] = ni * w + nj
        dat[:, k] = float(np.hypot(di, dj)) * enter
    # the directions are in increasing neighbour order, so each row's indices come out sorted
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(keep.sum(axis=1), out=indptr[1:])
    graph = csr_matrix((dat[keep], ind[keep], indptr), shape=(n, n))
    graph.has_sorted_indices = True
    return graph


class GlobalPlanner:
    """Plans on a grid and caches the goal's cost-to-go while the grid and goal are unchanged."""

    def __init__(self, params: PlannerParams | None = None) -> None:
        self.params = params or PlannerParams()
        self._grid: OccupancyGrid | None = None
        self._goal_cell: tuple[int, int] | None = None
        self._pred: np.ndarray | None = None
        self._dist: np.ndarray | None = None
        self._coarse: np.ndarray | None = None
        self._fine: GlobalPlanner | None = None
        self._smooth_grid: tuple[OccupancyGrid, OccupancyGrid] | None = None
        self._goal_pooled = 0
        self._escape: tuple[int, int] | None = None
        self.searches = 0
        """Number of Dijkstra searches run (for tests and benchmarks)."""

    def plan(
        self, grid: OccupancyGrid, start_xy: ArrayLike, goal_xy: ArrayLike, escape: bool = False
    ) -> np.ndarray | None:
        """(M, 2) path from ``start_xy`` to ``goal_xy`` (world frame), or None if unreachable.
        ``escape``: through the escape zone of a start that needs one (``needs_escape``; None
        for any other start: the plain search is the one to ask)."""
        p = self.params
        k = max(int(p.downsample), 1)
        res_c = grid.resolution_m * k
        start = np.asarray(start_xy, dtype=float)[:2]
        goal = np.asarray(goal_xy, dtype=float)[:2]
        if not (np.isfinite(start).all() and np.isfinite(goal).all()):
            return None
        s_ij = np.floor((start[::-1] - grid.origin_xy[::-1]) / res_c).astype(int)
        g_ij = np.floor((goal[::-1] - grid.origin_xy[::-1]) / res_c).astype(int)
        # the escape zone makes the search depend on the start's cell (cached while it stays)
        zone: tuple[int, int] | None = None
        if escape:
            if not needs_escape(grid, start, p):
                return None
            zone = (int(s_ij[0]), int(s_ij[1]))
        if grid is not self._grid or self._goal_cell != tuple(g_ij) or zone != self._escape:
            coarse = planning_cost(grid, p, start if zone is not None else None)
            hc, wc = coarse.shape
            if not (0 <= g_ij[0] < hc and 0 <= g_ij[1] < wc):
                return None
            # the goal cell itself is judged at full resolution (pooling must not hide it)
            self._goal_pooled = int(coarse[tuple(g_ij)])
            coarse[g_ij[0], g_ij[1]] = min(int(grid.cost_at(goal)), int(coarse[tuple(g_ij)]))
            graph = _reverse_graph(coarse, p.cost_weight)
            dist, pred = dijkstra(
                graph,
                directed=True,
                indices=int(g_ij[0] * wc + g_ij[1]),
                return_predecessors=True,
            )
            self._grid, self._goal_cell = grid, (int(g_ij[0]), int(g_ij[1]))
            self._escape = zone
            self._pred, self._dist, self._coarse = pred, dist, coarse
            self.searches += 1
        assert self._pred is not None and self._coarse is not None and self._dist is not None
        hc, wc = self._coarse.shape
        if not (0 <= s_ij[0] < hc and 0 <= s_ij[1] < wc):
            return None
        node = int(s_ij[0] * wc + s_ij[1])
        if not np.isfinite(self._dist[node]):
            return self._plan_fine(grid, start, goal, escape) if k > 1 and p.fine_fallback else None
        chain = [node]
        pred = self._pred
        goal_node = self._goal_cell[0] * wc + self._goal_cell[1]
        while node != goal_node:
            node = int(pred[node])
            if node < 0:
                return None
            chain.append(node)
        ij = np.stack(np.divmod(np.asarray(chain), wc), axis=1)
        xy = grid.origin_xy + (ij[:, ::-1] + 0.5) * res_c
        xy[0], xy[-1] = start, goal
        if len(xy) == 1:
            xy = np.stack([start, goal])
        if p.smooth:
            xy = _shortcut(xy, self._smoothing_grid(grid), p)
        out = _resample(xy, p.spacing_m)
        pooled_blocked = (
            self._goal_pooled >= INSCRIBED_COST
            or int(self._coarse[s_ij[0], s_ij[1]]) >= INSCRIBED_COST
        )  # only then can a leg cross a blocked fine cell (the search keeps off the others)
        if k > 1 and pooled_blocked and _reenters_blocked(grid, out):
            # pooling can put a free start or goal in a blocked planning cell, and the leg
            # between it and that cell's centre then crosses a fine cell the robot may not
            # enter: plan this query at full resolution instead (its own cache)
            return self._plan_fine(grid, start, goal, escape)
        return out

    def _plan_fine(
        self, grid: OccupancyGrid, start: np.ndarray, goal: np.ndarray, escape: bool
    ) -> np.ndarray | None:
        """The same query at the costmap's resolution (a planner of its own, with its own
        cache of the goal's cost-to-go)."""
        if self._fine is None:
            self._fine = GlobalPlanner(replace(self.params, downsample=1))
        return self._fine.plan(grid, start, goal, escape)

    def _smoothing_grid(self, grid: OccupancyGrid) -> OccupancyGrid:
        """``grid`` with the cells nearer an obstacle than ``min_clearance_m`` made inscribed,
        so that string pulling keeps the clearance the search kept (a shortcut judged on the
        plain cost could cut a corner inside it, where the local planner refuses to go)."""
        if self.params.min_clearance_m <= 0 or grid.clearance_m is None:
            return grid
        if self._smooth_grid is None or self._smooth_grid[0] is not grid:
            cost = planning_cost(grid, replace(self.params, downsample=1))
            self._smooth_grid = (grid, replace(grid, cost=cost))
        return self._smooth_grid[1]

    def cost_to_go(self) -> np.ndarray | None:
        """(Hc, Wc) cost-to-go of the last search on the planning grid (inf: unreachable)."""
        if self._dist is None or self._coarse is None:
            return None
        return self._dist.reshape(self._coarse.shape)


def _reenters_blocked(grid: OccupancyGrid, path: np.ndarray) -> bool:
    """Whether a path, checked every eighth of a cell, enters a cell the robot's centre may not
    (cost >= inscribed) after it has been in a free one (a start inside the inflation may leave
    it)."""
    d = np.diff(path, axis=0)
    n = max(int(np.ceil(8 * np.hypot(*d.T).max(initial=0.0) / grid.resolution_m)), 1)
    f = np.arange(n) / n
    pts = (path[:-1, None, :] + d[:, None, :] * f[None, :, None]).reshape(-1, 2)
    blocked = grid.cost_at(np.concatenate([pts, path[-1:]])) >= INSCRIBED_COST
    if not blocked.any() or blocked.all():
        return False
    return bool(blocked[int(np.argmax(~blocked)) :].any())


def _segment_costs(grid: OccupancyGrid, a: np.ndarray, bs: np.ndarray) -> np.ndarray:
    """Max cost of the cells each straight segment a -> bs[k] touches, exactly: every cell is
    probed between consecutive grid-line crossings, and around each crossing (so a segment that
    clips a cell's corner, or runs along a cell edge, sees that cell)."""
    res = grid.resolution_m
    rel_a = (a - grid.origin_xy) / res  # in cells
    rel_b = (bs - grid.origin_xy) / res
    d = rel_b - rel_a
    span = np.abs(np.floor(rel_b) - np.floor(rel_a)).sum(axis=1).max()
    m = int(span) + 2  # grid-line crossings per segment, at most
    ts = [np.zeros((len(bs), 1)), np.ones((len(bs), 1))]
    for ax in (0, 1):
        lo = np.minimum(rel_a[ax], rel_b[:, ax])
        lines = np.floor(lo)[:, None] + 1 + np.arange(m)[None, :]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            t = (lines - rel_a[ax]) / d[:, ax : ax + 1]
        ts.append(np.where((t > 0) & (t < 1), t, 1.0))
    t = np.sort(np.concatenate(ts, axis=1), axis=1)
    mid = 0.5 * (t[:, 1:] + t[:, :-1])
    pts = [a + (bs - a)[:, None, :] * mid[:, :, None]]
    cross = a + (bs - a)[:, None, :] * t[:, :, None]
    e = 1e-6 * res
    for ox, oy in ((e, e), (e, -e), (-e, e), (-e, -e)):
        pts.append(cross + np.array([ox, oy]))
    return grid.cost_at(np.concatenate(pts, axis=1)).max(axis=1)


def _sampled_costs(grid: OccupancyGrid, a: np.ndarray, bs: np.ndarray) -> np.ndarray:
    """Max cell cost along each straight segment a -> bs[k] (sampled every cell length): what a
    shortcut costs, compared with the path it replaces."""
    lengths = np.hypot(*(bs - a).T)
    n = max(int(np.ceil(lengths.max() / grid.resolution_m)) + 1, 2)
    f = np.linspace(0.0, 1.0, n)
    pts = a + (bs - a)[:, None, :] * f[None, :, None]
    return grid.cost_at(pts).max(axis=1)


def _shortcut(xy: np.ndarray, grid: OccupancyGrid, p: PlannerParams) -> np.ndarray:
    """Greedy string pulling: jump to the farthest vertex reachable by a no-costlier segment."""
    vert_cost = grid.cost_at(xy)
    out = [xy[0]]
    i, m = 0, len(xy)
    while i < m - 1:
        j_hi = min(i + p.smooth_lookahead, m - 1)
        cand = np.arange(i + 1, j_hi + 1)
        seg = _sampled_costs(grid, xy[i], xy[cand])
        along = np.maximum.accumulate(vert_cost[i + 1 : j_hi + 1])
        ok = (seg < INSCRIBED_COST) & (seg <= np.maximum(along, vert_cost[i]) + p.smooth_cost_slack)
        ok[0] = True
        # sampling can miss a cell the segment clips: confirm the farthest candidates exactly
        for c in np.nonzero(ok)[0][::-1]:
            if c == 0 or _segment_costs(grid, xy[i], xy[cand[c : c + 1]])[0] < INSCRIBED_COST:
                break
        j = int(cand[c])
        out.append(xy[j])
        i = j
    return np.asarray(out)


def _resample(xy: np.ndarray, spacing: float) -> np.ndarray:
    seg = np.hypot(*np.diff(xy, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] < 1e-9:
        return xy[[0, -1]]
    n = max(int(np.ceil(s[-1] / spacing)), 1) + 1
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, xy[:, 0]), np.interp(t, s, xy[:, 1])], axis=1)


def plan_path(
    grid: OccupancyGrid,
    start_xy: ArrayLike,
    goal_xy: ArrayLike,
    params: PlannerParams | None = None,
) -> np.ndarray | None:
    """(M, 2) smoothed path from start to goal on ``grid``, or None when there is none."""
    return GlobalPlanner(params).plan(grid, start_xy, goal_xy)


def cost_from(
    grid: OccupancyGrid,
    start_xy: ArrayLike,
    params: PlannerParams | None = None,
    escape: bool = False,
) -> tuple[np.ndarray, float]:
    """Path cost from ``start_xy`` to every planning cell, in one search: ((Hc, Wc) costs in
    metres weighted as the planner weighs them, inf where unreachable; planning cell size in
    metres). What ``navigation.viewpoints`` ranks many candidate goals by (it asks again at
    full resolution, as ``GlobalPlanner`` does, where ``fine_fallback`` says so). ``escape``: as
    ``GlobalPlanner.plan``'s (nothing reachable for a start that needs no escape zone)."""
    p = params or PlannerParams()
    k = max(int(p.downsample), 1)
    res_c = grid.resolution_m * k
    start = np.asarray(start_xy, dtype=float)[:2]
    if not np.isfinite(start).all():
        return np.full(planning_cost(grid, p).shape, np.inf), res_c
    zone = escape and needs_escape(grid, start, p)
    coarse = planning_cost(grid, p, start if zone else None)
    hc, wc = coarse.shape
    s_ij = np.floor((start[::-1] - grid.origin_xy[::-1]) / res_c).astype(int)
    if (escape and not zone) or not (0 <= s_ij[0] < hc and 0 <= s_ij[1] < wc):
        return np.full(coarse.shape, np.inf), res_c
    # the reverse graph lists the moves into each cell; its transpose, the moves out of it
    graph = _reverse_graph(coarse, p.cost_weight).transpose().tocsr()
    dist = dijkstra(graph, directed=True, indices=int(s_ij[0] * wc + s_ij[1]))
    return np.asarray(dist).reshape(hc, wc) * res_c, res_c


def path_blocked(grid: OccupancyGrid, path: np.ndarray, from_index: int = 0) -> bool:
    """True when any remaining path point lies in a cell the robot's centre may not enter."""
    rest = path[from_index:]
    if len(rest) == 0:
        return False
    return bool((grid.cost_at(rest) >= INSCRIBED_COST).any())
