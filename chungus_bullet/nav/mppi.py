"""MPPI on the BEV traversability map (paper Sec. III-D; Williams et al. 2017).

Kinodynamic model (Gasparino et al., WayFAST), a unicycle with traction:
    x' = mu * v * cos(theta),   y' = mu * v * sin(theta),   theta' = nu * omega,
mu = the map's traversability at the state (floored at `mu_min` so a rollout that starts in a
bad cell can still leave it), nu = 1.

Each tick: sample K control sequences u + eps (eps ~ N(0, diag(noise_std^2)) per step,
AR(1)-correlated along the horizon), a few samples
around zero instead of u, sample 0 = u itself), roll them out for T steps, cost each
    S_k = w_goal * terminal_cost(x_T)                       terminal error
        + w_effort * sum_t (v^2 / v_max^2 + w^2 / w_max^2) dt   control effort
        + w_smooth * sum_t (w_t+1 - w_t)^2                     (and its smoothness)
        + w_reverse * sum_t max(-v, 0) / |v_min| dt              reversing (allowed, not preferred:
                                                                the camera looks forward)
        + sum_t penalty(trav(x_t)) dt                       low-traversability states
with penalty = w_lethal for trav < lethal_threshold (obstacles, leaving the map),
w_trav * risk below trav_threshold (risk rises linearly from 0 at trav_threshold to 1 at
lethal_threshold, so cells predicted ~0.3 - 0.45 - thin obstacles seen blurred - are avoided
when there is another way), plus w_clearance within `clearance`
of a lethal cell (the robot's dynamics lag the model; keep a margin); weights
    w_k = exp(-(S_k - min S) / lambda) / sum;   u <- u + sum_k w_k eps_k;
send u[0], shift u by one step (warm start).

Terminal cost: "distance to the waypoint" measured on the map, i.e. a Dijkstra cost-to-go from
the waypoint over the current BEV map (cell cost grows as traversability drops, obstacles cost
`lethal_cost` per metre, risky cells `guide_risk_cost * risk` extra), recomputed every
`guide_period` solves or when the goal changes. On a map with no obstacles it equals the
Euclidean distance; with obstacles it keeps the controller out of dead ends that a straight-line
terminal cost would drive it into.

All the numerics are pure batched numpy functions (K samples x T steps) testable without pybullet.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from ..errors import UserError
from ..settings import documented, setting


@documented
@dataclass(frozen=True)
class MPPIConfig:
    """The MPPI controller: sampling, the model, the cost weights, the terminal guide (this module's
    docstring; paper Sec. III-D)."""
    num_samples: int = setting(1024, "K: control sequences sampled per solve")
    horizon: int = setting(30, "T: steps of a rollout (3 s at 0.1 s)")
    dt: float = setting(0.1, "[s] rollout step = control period (set by the run from sim.control_dt)")
    v_min: float = setting(-0.3, "[m/s] < 0: the robot may back out of a tight spot - only when it stands in a "
                                 "lethal cell of the map (inside an obstacle's footprint margin); elsewhere the "
                                 "camera cannot see where it would reverse to")
    v_max: float = setting(1.0, "[m/s] the speed limit (set by the run from sim.max_speed)")
    w_max: float = setting(1.5, "[rad/s] the yaw-rate limit (set by the run from sim.max_yaw_rate)")
    noise_std: tuple[float, float] = setting((0.3, 0.6), "exploration std of (v [m/s], w [rad/s])")
    noise_correlation: float = setting(0.8, "AR(1) coefficient of the noise between steps")
    zero_mean_fraction: float = setting(0.05, "fraction of samples drawn around zero control")
    temperature: float = setting(0.3, "lambda of the sample weights exp(-(S_k - min S) / lambda)")
    mu_min: float = setting(0.1, "traction floor in the model")
    nu: float = setting(1.0, "yaw-rate factor of the model")
    w_goal: float = setting(2.0, "per metre of terminal cost-to-go")
    w_effort: float = setting(0.05, "per second of v^2 / v_max^2 + w^2 / w_max^2 (control effort)")
    w_smooth: float = setting(0.3, "per (rad/s)^2 of yaw-rate change between steps")
    w_reverse: float = setting(2.0, "per second at full reverse speed")
    block_steps: int = setting(10, "the plan is \"blocked\" when its first block_steps states include at least "
                                   "block_lethal lethal ones")
    block_lethal: int = setting(3, "lethal states among the first block_steps that make the plan \"blocked\"")
    w_trav: float = setting(60.0, "per second at full risk (trav_risk in nav/mppi.py)")
    trav_threshold: float = setting(0.45, "traversability at or above which a state has no risk penalty")
    lethal_threshold: float = setting(0.2, "traversability below which a cell is treated as an obstacle")
    w_lethal: float = setting(300.0, "per second in a lethal cell")
    clearance: float = setting(0.3, "[m] band around lethal cells with a soft penalty")
    w_clearance: float = setting(6.0, "per second inside the clearance band")
    guide: str = setting("dijkstra", "terminal cost: dijkstra (on the map) | euclidean")
    guide_period: int = setting(10, "solves between cost-to-go recomputations")
    guide_downsample: int = setting(2, "cost-to-go grid = map grid / this (min-pooled)")
    guide_trav_weight: float = setting(4.0, "cost-to-go cell cost = 1 + weight * (1 - trav) + guide_risk_cost * "
                                            "risk per metre")
    guide_risk_cost: float = setting(100.0, "per metre at full risk in the cost-to-go (see guide_trav_weight)")
    lethal_cost: float = setting(1000.0, "per metre through a lethal cell in the cost-to-go (only if no other way)")
    guide_clearance_cost: float = setting(8.0, "per metre through the clearance band in the cost-to-go")
    seed: int = setting(0, "the noise generator's seed (set by the run from its seed)")

    DERIVED: ClassVar[tuple[str, ...]] = ("v_max", "w_max", "dt", "seed")   # a run sets them from sim and seed

    def __post_init__(self):
        if self.num_samples < 2 or self.horizon < 1:
            raise UserError("MPPI needs num_samples >= 2 and horizon >= 1")
        if not self.dt > 0 or not self.temperature > 0:
            raise UserError("MPPI dt and temperature must be positive")
        if not self.v_max > self.v_min or not self.v_max > 0:
            raise UserError("MPPI v_max must be positive and exceed v_min")
        if self.guide not in ("dijkstra", "euclidean"):
            raise UserError(f"unknown MPPI guide {self.guide!r} (dijkstra | euclidean)")
        if not 0.0 <= self.zero_mean_fraction < 1.0:
            raise UserError("zero_mean_fraction must be in [0, 1)")
        if self.guide_downsample < 1 or self.guide_period < 1:
            raise UserError("guide_downsample and guide_period must be >= 1")


# ----------------------------------------------------------------------------- pure functions

def lookup(grid: np.ndarray, origin, resolution: float, x: np.ndarray, y: np.ndarray,
           outside: float = 0.0) -> np.ndarray:
    """Nearest-cell value of `grid` (row = y, column = x) at world points; `outside` off the grid."""
    col = np.floor((x - origin[0]) * (1.0 / resolution)).astype(np.int64)
    row = np.floor((y - origin[1]) * (1.0 / resolution)).astype(np.int64)
    h, w = grid.shape
    inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
    # np.minimum / np.maximum, not np.clip: the same integers without np.clip's per-call overhead
    # (this runs ~60 times per MPPI solve)
    vals = grid[np.minimum(np.maximum(row, 0), h - 1), np.minimum(np.maximum(col, 0), w - 1)]
    return np.where(inside, vals, outside)


def bilinear(grid: np.ndarray, origin, resolution: float, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear value of `grid` at world points (cell centres at +0.5); clamped at the edges."""
    h, w = grid.shape
    fc = np.clip((x - origin[0]) / resolution - 0.5, 0.0, w - 1.0)
    fr = np.clip((y - origin[1]) / resolution - 0.5, 0.0, h - 1.0)
    c0 = np.minimum(fc.astype(np.int64), w - 2) if w > 1 else np.zeros_like(fc, dtype=np.int64)
    r0 = np.minimum(fr.astype(np.int64), h - 2) if h > 1 else np.zeros_like(fr, dtype=np.int64)
    c1 = np.minimum(c0 + 1, w - 1)
    r1 = np.minimum(r0 + 1, h - 1)
    ac = fc - c0
    ar = fr - r0
    top = grid[r0, c0] * (1 - ac) + grid[r0, c1] * ac
    bot = grid[r1, c0] * (1 - ac) + grid[r1, c1] * ac
    return top * (1 - ar) + bot * ar


def rollout(state, controls: np.ndarray, trav_map: np.ndarray, origin, resolution: float,
            dt: float, mu_min: float = 0.1, nu: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Unicycle-with-traction rollouts.

    state (3,) = (x, y, yaw); controls (K, T, 2) = (v, w) -> states (K, T + 1, 3) and the map's
    traversability at each state before its step, trav (K, T + 1) (0 off the map).
    """
    K, T, _ = controls.shape
    states = np.empty((K, T + 1, 3))
    trav = np.empty((K, T + 1))
    x = np.full(K, float(state[0]))
    y = np.full(K, float(state[1]))
    th = np.full(K, float(state[2]))
    v = controls[:, :, 0]
    w = controls[:, :, 1]
    for t in range(T):
        states[:, t, 0], states[:, t, 1], states[:, t, 2] = x, y, th
        tr = lookup(trav_map, origin, resolution, x, y, 0.0)
        trav[:, t] = tr
        mu = np.maximum(tr, mu_min)
        step = mu * v[:, t] * dt
        x = x + step * np.cos(th)
        y = y + step * np.sin(th)
        th = th + nu * w[:, t] * dt
    states[:, T, 0], states[:, T, 1], states[:, T, 2] = x, y, th
    trav[:, T] = lookup(trav_map, origin, resolution, x, y, 0.0)
    return states, trav


def trav_risk(trav: np.ndarray, cfg: MPPIConfig) -> np.ndarray:
    """0 at or above trav_threshold, rising linearly to 1 at lethal_threshold."""
    return np.clip((cfg.trav_threshold - trav) / (cfg.trav_threshold - cfg.lethal_threshold), 0.0, 1.0)


def trav_penalty(trav: np.ndarray, cfg: MPPIConfig) -> np.ndarray:
    """Per-state penalty rate [cost/s] for low traversability (obstacles and off-map: w_lethal)."""
    return np.where(trav < cfg.lethal_threshold, cfg.w_lethal, cfg.w_trav * trav_risk(trav, cfg))


def control_costs(controls: np.ndarray, cfg: MPPIConfig) -> np.ndarray:
    """Per-rollout (K,) control cost: effort and reversing (x dt) plus yaw-rate smoothness."""
    v, w = controls[:, :, 0], controls[:, :, 1]
    effort = ((v / cfg.v_max) ** 2 + (w / cfg.w_max) ** 2).sum(axis=1)
    cost = cfg.dt * cfg.w_effort * effort + cfg.w_smooth * (np.diff(w, axis=1) ** 2).sum(axis=1)
    if cfg.v_min < 0 and cfg.w_reverse > 0:
        cost = cost + cfg.dt * cfg.w_reverse * (np.maximum(-v, 0.0) / -cfg.v_min).sum(axis=1)
    return cost


def clearance_band(trav_map: np.ndarray, resolution: float, cfg: MPPIConfig) -> np.ndarray:
    """(H, W) uint8: 1 within `cfg.clearance` of a lethal cell (lethal cells included)."""
    import cv2

    lethal = (trav_map < cfg.lethal_threshold).astype(np.uint8)
    n = int(math.ceil(cfg.clearance / resolution))
    if n <= 0 or not lethal.any():
        return lethal
    yy, xx = np.mgrid[-n : n + 1, -n : n + 1]
    disc = ((xx * xx + yy * yy) * resolution ** 2 <= cfg.clearance ** 2 + 1e-9).astype(np.uint8)
    return cv2.dilate(lethal, disc)


def mppi_weights(costs: np.ndarray, temperature: float) -> np.ndarray:
    """w_k = exp(-(S_k - min S) / lambda), normalised."""
    z = np.exp(-(costs - costs.min()) / temperature)
    return z / z.sum()


def _pool(a: np.ndarray, f: int, op) -> np.ndarray:
    """(H, W) -> (H // f, W // f) by `op` (np.minimum / np.maximum) over f x f blocks; the same
    values as a.reshape(hc, f, wc, f).min(axis=(1, 3)) at a fraction of the cost."""
    hc, wc = a.shape[0] // f, a.shape[1] // f
    out = a[0: hc * f: f, 0: wc * f: f].copy()
    for i in range(f):
        for j in range(f):
            if i or j:
                op(out, a[i: hc * f: f, j: wc * f: f], out=out)
    return out


_NEIGHBOURS = ((0, 1), (1, 0), (1, 1), (1, -1))
_GRAPH_CACHE: dict = {}


def _grid_graph(hc: int, wc: int):
    """The 8-connected grid's edges (each once) for an (hc, wc) grid, cached per shape: the edge
    ends a, b (per neighbour offset) and the CSR structure (indices, indptr) with, for each CSR
    entry, which edge it holds - so a new map only fills in the edge costs."""
    key = (hc, wc)
    if key not in _GRAPH_CACHE:
        from scipy.sparse import coo_matrix

        idx = np.arange(hc * wc).reshape(hc, wc)
        ends = []
        for dr, dc in _NEIGHBOURS:
            a = idx[max(0, -dr): hc - max(0, dr), max(0, -dc): wc - max(0, dc)].reshape(-1)
            b = idx[max(0, dr): hc + min(0, dr) or None, max(0, dc): wc + min(0, dc) or None].reshape(-1)
            ends.append((a, b))
        rows = np.concatenate([a for a, _ in ends])
        cols = np.concatenate([b for _, b in ends])
        ids = np.arange(1, len(rows) + 1, dtype=np.float64)      # 1-based: no explicit zero to drop
        g = coo_matrix((ids, (rows, cols)), shape=(hc * wc, hc * wc)).tocsr()
        order = g.data.astype(np.int64) - 1
        if len(_GRAPH_CACHE) > 8:
            _GRAPH_CACHE.clear()
        _GRAPH_CACHE[key] = (ends, g.indices.copy(), g.indptr.copy(), order)
    return _GRAPH_CACHE[key]


def cost_to_go(trav_map: np.ndarray, origin, resolution: float, goal, cfg: MPPIConfig
               ) -> tuple[np.ndarray, np.ndarray, float]:
    """Dijkstra cost-to-go [m-equivalent] from `goal` over the map, on a grid downsampled by
    `cfg.guide_downsample` (min-pooled, so thin obstacles survive). Returns (field, origin, res)."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    f = cfg.guide_downsample
    h, w = trav_map.shape
    hc, wc = h // f, w // f
    coarse = _pool(trav_map, f, np.minimum)
    res = resolution * f
    cell = np.where(coarse < cfg.lethal_threshold, cfg.lethal_cost,
                    1.0 + cfg.guide_trav_weight * (1.0 - coarse)
                    + cfg.guide_risk_cost * trav_risk(coarse, cfg)).astype(np.float64)
    if cfg.clearance > 0 and cfg.guide_clearance_cost > 0:
        # the clearance band costs extra, so the guide prefers gaps the controller fits through
        band = _pool(clearance_band(trav_map, resolution, cfg), f, np.maximum)
        cell = cell + cfg.guide_clearance_cost * band
    ends, indices, indptr, order = _grid_graph(hc, wc)
    flat = cell.reshape(-1)
    data = np.concatenate([0.5 * (flat[a] + flat[b]) * (res * math.hypot(dr, dc))
                           for (a, b), (dr, dc) in zip(ends, _NEIGHBOURS)])
    graph = csr_matrix((data[order], indices, indptr), shape=(hc * wc, hc * wc))
    gc = int(np.clip(np.floor((goal[0] - origin[0]) / res), 0, wc - 1))
    gr = int(np.clip(np.floor((goal[1] - origin[1]) / res), 0, hc - 1))
    dist = dijkstra(graph, directed=False, indices=gr * wc + gc).reshape(hc, wc)
    # from the goal cell's centre to the goal itself
    centre = np.array([origin[0] + (gc + 0.5) * res, origin[1] + (gr + 0.5) * res])
    dist = dist + float(np.hypot(*(centre - np.asarray(goal[:2], float))))
    finite = np.isfinite(dist)
    if not finite.all():
        dist[~finite] = dist[finite].max() + 1.0 if finite.any() else 0.0
    return dist.astype(np.float64), np.asarray(origin, float), res


# ----------------------------------------------------------------------------- the controller

@dataclass
class MPPIInfo:
    cost_min: float = 0.0
    cost_mean: float = 0.0
    guide_recomputed: bool = False
    best_states: np.ndarray | None = None     # (T + 1, 3) rollout of the updated nominal sequence
    lethal_ahead: int = 0                     # lethal states among its first block_steps
    blocked: bool = False                     # lethal_ahead >= block_lethal: the best plan the
                                              #     controller found runs into an obstacle


class MPPI:
    """Stateful wrapper: the nominal control sequence (warm start) and the cost-to-go guide."""

    def __init__(self, config: MPPIConfig = MPPIConfig()):
        self.config = config
        self.rng = np.random.default_rng(config.seed)
        self.nominal = np.zeros((config.horizon, 2))
        self.nominal[:, 0] = 0.5 * config.v_max     # start from half speed, straight
        self.info = MPPIInfo()
        self._guide = None
        self._guide_goal = None
        self._solves_since_guide = 0
        self._rate = None           # per-cell running cost of the last map (the map is not copied:
        self._rate_src = None       # pass a new array when the map changes, as the episode does)

    @property
    def guide(self) -> tuple[np.ndarray, np.ndarray, float] | None:
        """The current cost-to-go guide (field, origin, res) toward `guide_goal`, or None."""
        return self._guide

    @property
    def guide_goal(self) -> tuple[float, float] | None:
        return self._guide_goal

    def reset(self) -> None:
        self.nominal[:] = 0.0
        self.nominal[:, 0] = 0.5 * self.config.v_max
        self._guide = None
        self._guide_goal = None

    def _terminal(self, xy: np.ndarray, goal, trav_map, origin, resolution) -> np.ndarray:
        c = self.config
        if c.guide == "euclidean":
            return np.hypot(xy[:, 0] - goal[0], xy[:, 1] - goal[1])
        goal = (float(goal[0]), float(goal[1]))
        if (self._guide is None or self._guide_goal != goal
                or self._solves_since_guide >= c.guide_period):
            self._guide = cost_to_go(trav_map, origin, resolution, goal, c)
            self._guide_goal = goal
            self._solves_since_guide = 0
            self.info.guide_recomputed = True
        field, g_origin, g_res = self._guide
        return bilinear(field, g_origin, g_res, xy[:, 0], xy[:, 1])

    def solve(self, state, goal, trav_map: np.ndarray, map_origin, resolution: float,
              traction_map: np.ndarray | None = None) -> tuple[float, float]:
        """One MPPI iteration from `state` (x, y, yaw) toward `goal` (x, y) -> twist (v, w).

        `trav_map` is the BEV traversability map the costs read (footprint-aware: obstacles grown
        by the robot's radius); `traction_map` (same grid, default `trav_map`) gives the model's
        mu - the ground itself, so a robot that stands close to an obstacle can still drive away."""
        c = self.config
        if not (isinstance(trav_map, np.ndarray) and trav_map.dtype == np.float32):
            trav_map = np.asarray(trav_map, dtype=np.float32)
        if trav_map.ndim != 2:
            raise UserError(f"trav_map must be (H, W), got shape {trav_map.shape}")
        mu_map = trav_map if traction_map is None else np.asarray(traction_map, dtype=np.float32)
        if mu_map.shape != trav_map.shape:
            raise UserError("traction_map and trav_map must have the same shape")
        self.info = MPPIInfo()
        self._solves_since_guide += 1
        K, T = c.num_samples, c.horizon
        # temporally correlated exploration (AR(1), stationary std = noise_std): a sample is a
        # different manoeuvre, not jitter that averages out over the horizon
        white = self.rng.standard_normal((K, T, 2))
        eps = np.empty_like(white)
        a = c.noise_correlation
        eps[:, 0] = white[:, 0]
        for t in range(1, T):
            eps[:, t] = a * eps[:, t - 1] + math.sqrt(1.0 - a * a) * white[:, t]
        eps *= np.asarray(c.noise_std)
        eps[0] = 0.0
        base = np.broadcast_to(self.nominal, (K, T, 2)).copy()
        n_zero = int(c.zero_mean_fraction * K)
        if n_zero:
            base[K - n_zero :] = 0.0
        u = base + eps
        here = lookup(trav_map, map_origin, resolution, np.array([float(state[0])]), np.array([float(state[1])]), 0.0)[0]
        v_lo = c.v_min if here < c.lethal_threshold else max(c.v_min, 0.0)
        u[:, :, 0] = np.clip(u[:, :, 0], v_lo, c.v_max)
        u[:, :, 1] = np.clip(u[:, :, 1], -c.w_max, c.w_max)
        states, _ = rollout(state, u, mu_map, map_origin, resolution, c.dt, c.mu_min, c.nu)
        terminal = self._terminal(states[:, -1, :2], goal, trav_map, map_origin, resolution)
        # running cost rate per cell (low-traversability penalty + clearance band), cached per map
        if self._rate_src is not trav_map:
            rate = trav_penalty(trav_map, c)
            if c.clearance > 0 and c.w_clearance > 0:
                rate = rate + c.w_clearance * clearance_band(trav_map, resolution, c)
            self._rate, self._rate_src = rate.astype(np.float32), trav_map
        running = lookup(self._rate, map_origin, resolution, states[:, 1:, 0], states[:, 1:, 1],
                         c.w_lethal + c.w_clearance).sum(axis=1)
        S = c.w_goal * terminal + c.dt * running + control_costs(u, c)
        wts = mppi_weights(S, c.temperature)
        # u <- u + sum_k w_k eps_k, with eps_k the (clipped) offset of sample k from the nominal
        self.nominal = self.nominal + np.tensordot(wts, u - self.nominal[None], axes=1)
        self.nominal[:, 0] = np.clip(self.nominal[:, 0], v_lo, c.v_max)
        self.nominal[:, 1] = np.clip(self.nominal[:, 1], -c.w_max, c.w_max)
        v, w = float(self.nominal[0, 0]), float(self.nominal[0, 1])
        self.info.cost_min = float(S.min())
        self.info.cost_mean = float(S.mean())
        best, _ = rollout(state, self.nominal[None], mu_map, map_origin, resolution, c.dt, c.mu_min, c.nu)
        self.info.best_states = best[0]
        ahead = best[0, 1 : c.block_steps + 1]
        tr = lookup(trav_map, map_origin, resolution, ahead[:, 0], ahead[:, 1], 0.0)
        self.info.lethal_ahead = int((tr < c.lethal_threshold).sum())
        self.info.blocked = self.info.lethal_ahead >= c.block_lethal
        # warm start: shift by one step, repeat the last control
        self.nominal = np.concatenate([self.nominal[1:], self.nominal[-1:]], axis=0)
        return v, w


@dataclass
class WaypointFollower:
    """Waypoint sequencing: the current waypoint advances when the robot is within `tolerance`."""

    waypoints: np.ndarray            # (N, 2)
    tolerance: float = 1.0           # [m]
    index: int = 0
    reached_at: list = field(default_factory=list)   # sim time each waypoint was reached

    def __post_init__(self):
        self.waypoints = np.asarray(self.waypoints, dtype=float).reshape(-1, 2)
        if len(self.waypoints) == 0:
            raise UserError("a route needs at least one waypoint")
        if not self.tolerance > 0:
            raise UserError(f"reach tolerance must be positive, got {self.tolerance}")

    @property
    def done(self) -> bool:
        return self.index >= len(self.waypoints)

    @property
    def current(self) -> np.ndarray:
        return self.waypoints[min(self.index, len(self.waypoints) - 1)]

    def distance(self, xy) -> float:
        return float(np.hypot(*(np.asarray(xy[:2], float) - self.current)))

    def update(self, xy, t: float = 0.0) -> bool:
        """Advance past every waypoint within tolerance; True when the final goal is reached."""
        while not self.done and self.distance(xy) <= self.tolerance:
            self.reached_at.append(float(t))
            self.index += 1
        return self.done
