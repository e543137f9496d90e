"""How an episode ends: one rule each (docs/ARCHITECTURE.md, "One episode").

    success   every waypoint reached in order (nav/mppi.py WaypointFollower)
    crash     a collision (the simulator's RobotState.crashed)
    stuck     every pose of the last `limits.stuck_time` s of driving lies within `limits.stuck_radius`
              of the current one (a detour that moves away from the goal is not stuck; oscillating
              in place is), checked every 5th tick; or the simulator's stuck flag held for a quarter
              of stuck_time
    timeout   driving time beyond `limits.timeout_s`, else 60 s + 3 x the shortest feasible route
              through the waypoints at `sim.max_speed`

`JackalNavEnv` applies them after every step; success and crash terminate the episode (states
of the task), stuck and timeout truncate it.
"""
from __future__ import annotations

from collections import deque

import numpy as np

TERMINAL = ("success", "crash")         # terminated; the others truncate


def shortest_feasible_length(spec, task) -> float | None:
    """Length [m] of the shortest route through the task's waypoints on the ground truth (the
    planner's grid: solid objects inflated by its robot radius, impassable ground blocked; cost-blind,
    so the length, not the preferred ground, counts); None if there is none."""
    from ..sim import planner

    path = planner.plan_route(planner.plan_grid(spec), task.route(), cost_weight=0.0)
    return None if path is None else planner.path_length(path)


def time_limit(limits, sim, route_length: float, shortest: float | None) -> float:
    """The timeout [s] of driving: `limits.timeout_s`, else 60 s + 3 x the shortest feasible
    route (the straight route when none is feasible) at top speed."""
    if limits.timeout_s is not None:
        return float(limits.timeout_s)
    return 60.0 + 3.0 * (shortest if shortest is not None else route_length) / sim.max_speed


class StuckRule:
    """The stuck ending: the recent poses (every physics step, the braking ones included) and the
    time the simulator's stuck flag has held."""

    def __init__(self, stuck_time: float, stuck_radius: float, control_dt: float):
        self.stuck_time, self.stuck_radius = float(stuck_time), float(stuck_radius)
        self.recent: deque = deque(maxlen=int(stuck_time / control_dt) + 1)
        self.since: float | None = None

    def record(self, pose) -> None:
        self.recent.append((float(pose[0]), float(pose[1])))

    def check(self, state, t_start: float, tick: int) -> str | None:
        """The failure reason when the robot is stuck after this step, else None."""
        if float(state.t) - t_start >= self.stuck_time and tick % 5 == 0:
            here = np.asarray(state.pose[:2], float)
            window = np.array(self.recent)
            if np.hypot(*(window - here).T).max() < self.stuck_radius:
                self.since = None
                return f"moved less than {self.stuck_radius:g} m in {self.stuck_time:.0f} s on {state.terrain}"
        if state.stuck:
            self.since = self.since if self.since is not None else float(state.t)
            if float(state.t) - self.since > self.stuck_time / 4:
                return f"stuck on {state.terrain}"
            return None
        self.since = None
        return None
