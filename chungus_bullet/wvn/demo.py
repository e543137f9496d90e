"""WVN (5 min): a seeded teleoperation tour of the world under test before the task, with WVN
learning online (docs/ARCHITECTURE.md, "WVN"; WVN fact sheet sec. 9).

    tour = demo_tour(spec, task, seed)               # (N, 2) world path, the same for a world + seed
    stats = run_demo(env, predictor, tour, ...)      # drives it in a JackalNavEnv for demo_s of simulated time

The scripted operator sees: it plans on the ground truth (sim/planner.py: solid objects inflated
by 0.5 m, impassable ground blocked) through goals drawn in turn from soft
or unusual ground (tall grass, mud: ground-truth traversability below 0.8), ground 0.5-1.2 m from
a solid object, and any free ground, 4-15 m apart, anywhere in the task's area (reachable ground
within `TASK_AREA` of the task's route, the route's own surroundings included, as an operator shows
the robot where it is going to drive). It drives WVN's carrot follower (v = min(distance to a carrot 0.6 m
ahead, 0.5 m/s), w = clip(1.5 x heading error, 0.7 rad/s), turning in place when the carrot is
more than 0.8 rad off).
"""
from __future__ import annotations

import math
import time

import cv2
import numpy as np

from ..seeding import SeedTree

GOAL_MIN, GOAL_MAX = 4.0, 15.0      # [m] from one goal to the next
TASK_AREA = 8.0                     # [m] goals lie at most this far from the task's route
SOFT_BELOW = 0.8                    # ground-truth traversability of "soft or unusual" free ground
NEAR_SOLID = (0.5, 1.2)             # [m] from a solid object's footprint
LOOKAHEAD = 0.6                     # [m] carrot distance along the path
CLEARANCE = 0.5                     # [m] the tour's solid objects are inflated by this (the planner's
                                    #     0.3 m lets the carrot cut corners into a tree)
TURN_IN_PLACE = 0.8                 # [rad]
STALL_S = 15.0                      # [s] without progress along the path: on to the next goal


def _dist_m(mask: np.ndarray, res: float) -> np.ndarray:
    """Distance [m] of every cell to the nearest True cell of `mask`."""
    if not mask.any():
        return np.full(mask.shape, np.inf)
    return cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, 5) * res


def goal_pools(spec, task, grid) -> list[np.ndarray]:
    """The demonstration's goal cells, (M, 2) grid cells each, drawn from in turn: soft or unusual
    ground, ground near a solid object, any ground; all reachable from the task's start and
    within `TASK_AREA` of its route. Empty pools when the start is not on free ground."""
    from ..sim import planner

    res = grid.resolution
    free = ~grid.blocked
    s_cell = planner._snap(grid, grid.to_cell(np.asarray(task.start[:2], float)), 1.0)
    if s_cell is None:
        return [np.zeros((0, 2), int)] * 3
    _, comp = cv2.connectedComponents(free.astype(np.uint8), connectivity=8)
    reach = comp == comp[s_cell]
    route = np.zeros(grid.shape, np.uint8)
    pts = task.route()
    for a, b in zip(pts[:-1], pts[1:]):
        ca, cb = grid.to_cell(a)[::-1], grid.to_cell(b)[::-1]
        cv2.line(route, (int(ca[0]), int(ca[1])), (int(cb[0]), int(cb[1])), 1, 1)
    ok = reach & (_dist_m(route.astype(bool), res) <= TASK_AREA)
    d_solid = _dist_m(grid.solid, res)
    pools = [ok & (grid.traversability < SOFT_BELOW), ok & (d_solid >= NEAR_SOLID[0]) & (d_solid <= NEAR_SOLID[1]), ok]
    return [np.argwhere(p) for p in pools]


def demo_tour(spec, task, seed: int, length: float) -> np.ndarray:
    """(N, 2) world points of a tour from the task's start, at least `length` metres long when
    the world allows."""
    from ..sim import planner

    rng = SeedTree(seed).generator("wvn/demo-tour")
    grid = planner.plan_grid(spec, robot_radius=CLEARANCE)
    start = np.asarray(task.start[:2], float)
    pools = goal_pools(spec, task, grid)
    if not any(len(p) for p in pools):
        return start[None].copy()
    path = [start[None]]
    here, total, kind, fails = start, 0.0, 0, 0
    while total < length and fails < 60:
        cells = pools[kind % 3]
        kind += 1
        if not len(cells):
            fails += 1
            continue
        xy = grid.to_world(cells)
        d = np.hypot(*(xy - here).T)
        near = np.flatnonzero((d >= GOAL_MIN) & (d <= GOAL_MAX))
        if not len(near):
            near = np.argsort(d)[-max(1, len(d) // 10):]       # none at that range: a far one
        goal = xy[int(rng.choice(near))]
        leg = planner.plan(grid, here, goal, cost_weight=0.0)
        if leg is None or len(leg) < 2:
            fails += 1
            continue
        path.append(leg[1:])
        total += planner.path_length(np.vstack([here[None], leg[1:]]))
        here = leg[-1]
    return np.vstack(path)


class CarrotFollower:
    def __init__(self, path: np.ndarray, v_max: float, w_max: float):
        self.path = np.asarray(path, float)
        seg = np.hypot(*np.diff(self.path, axis=0).T) if len(self.path) > 1 else np.zeros(0)
        self.s = np.concatenate([[0.0], np.cumsum(seg)])
        self.v_max, self.w_max = v_max, w_max
        self.i = 0                                  # the nearest path point reached so far

    @property
    def done(self) -> bool:
        return self.i >= len(self.path) - 1

    def command(self, pose) -> tuple[float, float]:
        xy = np.asarray(pose[:2], float)
        hi = int(np.searchsorted(self.s, self.s[self.i] + 3.0))
        win = self.path[self.i:max(hi, self.i + 1) + 1]
        self.i += int(np.argmin(np.hypot(*(win - xy).T)))
        j = min(int(np.searchsorted(self.s, self.s[self.i] + LOOKAHEAD)), len(self.path) - 1)
        carrot = self.path[j]
        dx, dy = carrot - xy
        dist = math.hypot(dx, dy)
        if self.done and dist < 0.1:
            return 0.0, 0.0
        err = math.atan2(math.sin(math.atan2(dy, dx) - pose[2]), math.cos(math.atan2(dy, dx) - pose[2]))
        w = float(np.clip(1.5 * err, -self.w_max, self.w_max))
        v = 0.0 if abs(err) > TURN_IN_PLACE else float(min(1.0 * dist, self.v_max))
        return v, w

    def skip(self, metres: float) -> None:
        self.i = min(int(np.searchsorted(self.s, self.s[self.i] + metres)), len(self.path) - 1)


def run_demo(env, predictor, tour: np.ndarray, duration: float, v_max: float, w_max: float) -> dict:
    """Drive the tour in `env` (a JackalNavEnv of the world, without the task's endings: a
    teleoperation) for `duration` s of simulated time with WVN learning online; the stats."""
    predictor.begin_demo()
    wall0 = time.perf_counter()
    env.reset(options={"endings": False})
    base = env.unwrapped
    st = base.state
    t0, dt = float(st.t), base.config.sim.control_dt
    follow = CarrotFollower(tour, v_max, w_max)
    best_i, best_t, path = 0, t0, 0.0
    contacts = set()
    terrain: dict[str, float] = {}                      # [s] driven on each terrain class
    last = np.asarray(st.pose[:2], float)
    while float(st.t) - t0 < duration:
        predictor.on_tick(st)
        if base.sensors.camera is not None:
            predictor.observe(base.sensors.camera)
        if follow.done:
            break
        env.step(follow.command(st.pose))
        st = base.state
        contacts.update(c for c in st.contacts if c)
        terrain[st.terrain] = terrain.get(st.terrain, 0.0) + dt
        xy = np.asarray(st.pose[:2], float)
        path += float(np.hypot(*(xy - last)))
        last = xy
        if follow.i > best_i:
            best_i, best_t = follow.i, float(st.t)
        elif float(st.t) - best_t > STALL_S:              # stuck on something: on to the next goal
            follow.skip(3.0)
            best_i, best_t = follow.i, float(st.t)
    return {"time_s": round(float(st.t) - t0, 3), "path_m": round(path, 3), "tour_m": round(float(follow.s[-1]), 3),
            "wall_s": round(time.perf_counter() - wall0, 3), "touched": sorted(contacts), "crashed": bool(st.crashed),
            "terrain_s": {k: round(v, 1) for k, v in sorted(terrain.items(), key=lambda kv: -kv[1])}}
