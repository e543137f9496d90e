"""wvn/demo.py: the WVN (5 min) demonstration's goals cover the task's area, its route included."""
import numpy as np

from chungus_bullet.sim import planner
from chungus_bullet.sim.presets import resolve_world
from chungus_bullet.wvn import demo


def _route_distance(task, xy):
    pts = task.route()
    d = np.full(len(xy), np.inf)
    for a, b in zip(pts[:-1], pts[1:]):
        ab = b - a
        t = np.clip(((xy - a) @ ab) / max(ab @ ab, 1e-12), 0, 1)
        d = np.minimum(d, np.hypot(*(xy - (a + t[:, None] * ab)).T))
    return d


def test_goals_lie_in_the_task_area_route_surroundings_included():
    spec = resolve_world("lot")
    task = spec.task()
    grid = planner.plan_grid(spec, robot_radius=demo.CLEARANCE)
    soft, near_solid, anywhere = demo.goal_pools(spec, task, grid)
    d = _route_distance(task, grid.to_world(anywhere))
    assert d.max() <= demo.TASK_AREA + grid.resolution
    assert (d < 1.0).sum() > 100                   # ground on and beside the route is a goal
    assert len(near_solid) > 0 and len(near_solid) < len(anywhere)
    tour = demo.demo_tour(spec, task, seed=0, length=60.0)
    assert planner.path_length(tour) >= 60.0
    assert np.array_equal(tour, demo.demo_tour(spec, task, seed=0, length=60.0))
