import numpy as np
import pytest

from chungus_bullet.sim import planner as P
from chungus_bullet.sim.worldspec import spec_from_dict

# ----------------------------------------------------------------------------- small hand-made specs
# (also used by test_world.py)


def field_spec(objects=(), zones=(), meshes=None, bounds=(-10, -10, 10, 10), tasks=None, base="short_grass", markings=()):
    meshes = dict(meshes or {})
    d = {
        "schema_version": 1, "name": "test", "kind": "custom", "seed": 0, "bounds": list(bounds),
        "terrain": {"base": base, "resolution": 0.1, "zones": list(zones), "markings": list(markings)},
        "meshes": meshes, "objects": list(objects), "lighting": {},
        "tasks": tasks or [{"name": "t", "start": [-8.0, 0.0, 0.0], "waypoints": [[8.0, 0.0]]}],
    }
    return spec_from_dict(d)


def wall_with_gap_spec(gap_y=5.0):
    """A wall across x = 0 from y = -10 to gap_y - 1 and from gap_y + 1 to 10 (a 2 m gap)."""
    lo = gap_y - 1.0 + 10.0
    hi = 10.0 - (gap_y + 1.0)
    meshes = {"w_lo": {"procedural": "wall", "seed": 0, "params": {"length": lo, "height": 2.0, "thickness": 0.3}},
              "w_hi": {"procedural": "wall", "seed": 0, "params": {"length": hi, "height": 2.0, "thickness": 0.3}}}
    objects = [{"class": "wall", "mesh": "w_lo", "pose": [0.0, -10 + lo / 2, 0.0, 1.5707963], "scale": 1.0},
               {"class": "wall", "mesh": "w_hi", "pose": [0.0, 10 - hi / 2, 0.0, 1.5707963], "scale": 1.0}]
    return field_spec(objects, meshes=meshes)


def test_open_field_route_is_nearly_straight():
    spec = field_spec()
    grid = P.plan_grid(spec)
    path = P.plan(grid, (-8, 0), (8, 0))
    assert path is not None
    assert P.path_length(path) == pytest.approx(16.0, abs=0.5)
    assert np.allclose(path[0], (-8, 0), atol=0.2) and np.allclose(path[-1], (8, 0), atol=0.2)
    hit = P.straight_line_hit(grid, [(-8, 0), (8, 0)])
    assert not hit.blocked and not hit.solid_objects


def test_route_goes_through_the_gap_and_the_straight_line_hits_the_wall():
    spec = wall_with_gap_spec(gap_y=5.0)
    grid = P.plan_grid(spec)
    path = P.plan(grid, (-8, 0), (8, 0))
    assert path is not None
    crossing = path[np.argmin(np.abs(path[:, 0]))]
    assert 4.0 < crossing[1] < 6.0
    # every path cell keeps the robot radius from the wall
    assert not grid.blocked[tuple(grid.to_cell(path).T)].any()
    hit = P.straight_line_hit(grid, [(-8, 0), (8, 0)])
    assert hit.blocked and spec.objects[hit.solid_objects[0]].cls == "wall"


def test_gap_narrower_than_the_robot_is_closed():
    # two walls leaving 0.4 m: the inflated (0.3 m) obstacles close it
    meshes = {"w": {"procedural": "wall", "seed": 0, "params": {"length": 9.8, "height": 2.0, "thickness": 0.3}}}
    objects = [{"class": "wall", "mesh": "w", "pose": [0.0, -5.1, 0.0, 1.5707963], "scale": 1.0},
               {"class": "wall", "mesh": "w", "pose": [0.0, 5.1, 0.0, 1.5707963], "scale": 1.0}]
    grid = P.plan_grid(field_spec(objects, meshes=meshes))
    assert P.plan(grid, (-8, 0), (8, 0)) is None


def test_deep_mud_is_impassable_and_mud_is_avoided_when_cheap():
    band = [{"class": "deep_mud", "shape": "rect", "center": [0, 0], "size": [2, 20]}]
    grid = P.plan_grid(field_spec(zones=band))
    assert P.plan(grid, (-8, 0), (8, 0)) is None
    hit = P.straight_line_hit(grid, [(-8, 0), (8, 0)])
    assert hit.blocked and hit.bad_ground
    mud = [{"class": "mud", "shape": "circle", "center": [0, 0], "radius": 2.0}]
    grid = P.plan_grid(field_spec(zones=mud))
    path = P.plan(grid, (-8, 0), (8, 0))
    assert path is not None and P.path_length(path) > 16.2      # goes around the slow ground
    hit = P.straight_line_hit(grid, [(-8, 0), (8, 0)])
    assert hit.soft_ground and not hit.blocked


def test_grass_tufts_do_not_block_routes():
    meshes = {"g": {"procedural": "grass_tuft", "seed": 0, "params": {"size": [3, 20], "density": 3}}}
    objects = [{"class": "grass_tuft", "mesh": "g", "pose": [0, 0, 0, 0], "scale": 1.0}]
    zones = [{"class": "tall_grass", "shape": "rect", "center": [0, 0], "size": [3, 20]}]
    spec = field_spec(objects, zones=zones, meshes=meshes)
    grid = P.plan_grid(spec)
    assert not grid.solid.any()
    assert P.plan(grid, (-8, 0), (8, 0)) is not None
    hit = P.straight_line_hit(grid, [(-8, 0), (8, 0)], terrain=__import__(
        "chungus_bullet.sim.worldspec", fromlist=["TerrainMap"]).TerrainMap(spec))
    assert hit.tall_grass and not hit.blocked


def test_low_obstacle_footprint_is_rasterised():
    meshes = {"pb": {"procedural": "parking_block", "seed": 0}}
    objects = [{"class": "parking_block", "mesh": "pb", "pose": [0, 0, 0, 1.5707963], "scale": 1.0}]
    grid = P.plan_grid(field_spec(objects, meshes=meshes))
    r, c = grid.to_cell(np.array([0.0, 0.8]))
    assert grid.solid[r, c]                      # 1.8 m long, rotated along y
    r, c = grid.to_cell(np.array([0.0, 1.1]))
    assert not grid.solid[r, c] and grid.blocked[r, c]     # inflated
    hit = P.straight_line_hit(grid, [(-8, 0), (8, 0)])
    assert hit.solid_objects == [0]


def test_route_through_waypoints_and_snap():
    grid = P.plan_grid(field_spec())
    path = P.plan_route(grid, [(-8, -8), (8, -8), (8, 8)])
    assert path is not None and P.path_length(path) == pytest.approx(32.0, abs=1.0)
    assert np.allclose(path[-1], (8, 8), atol=0.2)
