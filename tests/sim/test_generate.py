from pathlib import Path

import numpy as np
import pytest

from chungus_bullet.errors import UserError
from chungus_bullet.sim import generate as G
from chungus_bullet.sim import planner as P
from chungus_bullet.sim.classes import CLASSES
from chungus_bullet.sim.layout import dist_to_polyline
from chungus_bullet.sim.taskcheck import check_task, strip_samples
from chungus_bullet.sim.worldspec import TerrainMap, dumps_world, spec_from_dict

ROOT = Path(__file__).resolve().parents[2]
_CACHE: dict = {}


def gen(kind, seed=0):
    if (kind, seed) not in _CACHE:
        _CACHE[(kind, seed)] = G.generate_world(kind, seed, return_checks=True)
    return _CACHE[(kind, seed)]


@pytest.mark.parametrize("kind", G.GENERATED_KINDS)
def test_same_kind_and_seed_give_the_same_bytes(kind):
    spec, _ = gen(kind)
    again = G.generate_world(kind, 0)
    assert dumps_world(spec) == dumps_world(again)


@pytest.mark.parametrize("kind", G.GENERATED_KINDS)
def test_presets_are_the_generator_output(kind):
    spec, _ = gen(kind)
    assert (ROOT / "worlds" / f"{kind}.json").read_text() == dumps_world(spec)


def test_another_seed_gives_another_world():
    a, _ = gen("forest", 0)
    b, _ = gen("forest", 1)
    assert dumps_world(a) != dumps_world(b)


@pytest.mark.parametrize("kind", G.GENERATED_KINDS)
def test_generated_specs_validate_and_stay_compact(kind, tmp_path):
    spec, _ = gen(kind)
    import json
    again = spec_from_dict(json.loads(dumps_world(spec)), base_dir=tmp_path)
    assert dumps_world(again) == dumps_world(spec)
    assert spec.kind == kind and spec.seed == 0
    xmin, ymin, xmax, ymax = spec.bounds
    assert (xmax - xmin) <= 70 and (ymax - ymin) <= 70
    assert 40 <= len(spec.objects) <= 220
    for o in spec.objects:
        assert xmin <= o.pose[0] <= xmax and ymin <= o.pose[1] <= ymax
        assert spec.meshes[o.mesh]["procedural"]


EXPECTED_TASKS = {
    "forest": [("forest", 50.0, 3)],
    "warehouse": [("warehouse", 45.0, 2)],
    "lot": [("lot", 50.0, 1)],
    "dark_lot": [("dark_lot", 50.0, 1), ("dark_lot_star", 45.0, 1)],
}


@pytest.mark.parametrize("kind", G.GENERATED_KINDS)
def test_tasks_match_the_paper_and_pass_the_checks(kind):
    spec, checks = gen(kind)
    assert [(t.name, len(t.waypoints)) for t in spec.tasks] == [(n, k) for n, _, k in EXPECTED_TASKS[kind]]
    terrain = TerrainMap(spec)
    grid = P.plan_grid(spec, terrain=terrain)
    for task, (_, length, _), chk in zip(spec.tasks, EXPECTED_TASKS[kind], checks):
        assert abs(task.length() - length) <= 0.15 * length, (task.name, task.length())
        assert chk.ok, chk.reason
        # a route exists on the ground truth ...
        path = P.plan_route(grid, task.route())
        assert path is not None
        assert not grid.blocked[tuple(grid.to_cell(path).T)].any()
        # ... and driving straight at the waypoints does not work
        hit = P.straight_line_hit(grid, task.route(), terrain=terrain)
        assert hit.blocked
        # the start faces the first waypoint
        (x, y, yaw), (wx, wy) = task.start, task.waypoints[0]
        if kind != "warehouse":
            assert abs(np.angle(np.exp(1j * (np.arctan2(wy - y, wx - x) - yaw)))) < 0.05


@pytest.mark.parametrize("kind", ["forest", "lot", "dark_lot"])
def test_lidar_blind_hazards_lie_on_the_straight_lines(kind):
    """Low obstacles (under the 2D LiDAR's plane) and tall grass (a wall to it) on the lines."""
    spec, checks = gen(kind)
    terrain = TerrainMap(spec)
    grid = P.plan_grid(spec, terrain=terrain)
    for task in spec.tasks:
        hit = P.straight_line_hit(grid, task.route(), terrain=terrain)
        low = [spec.objects[i].cls for i in hit.solid_objects
               if CLASSES[spec.objects[i].cls].solid and not CLASSES[spec.objects[i].cls].lidar_visible]
        assert low, (task.name, [spec.objects[i].cls for i in hit.solid_objects])
        assert hit.tall_grass, task.name
        samples = strip_samples(task.route(), 3.0)
        near = {int(v) for v in np.unique(terrain.class_at(samples[:, 0], samples[:, 1]))}
        assert near & {CLASSES[n].id for n in ("mud", "deep_mud", "water")}
        assert CLASSES["tall_grass"].id in near


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_warehouse_line_is_blocked_only_by_lidar_visible_things(seed):
    """The paper's LiDAR baseline succeeds in the warehouse: what blocks the aisle rises into the
    LiDAR plane (box stacks, pallets carrying a load); an empty pallet lies at the aisle's side."""
    spec, _ = gen("warehouse", seed)
    terrain = TerrainMap(spec)
    grid = P.plan_grid(spec, terrain=terrain)
    task = spec.tasks[0]
    hit = P.straight_line_hit(grid, task.route(), terrain=terrain)
    boxes = [o.pose[:2] for o in spec.objects if o.cls == "box"]
    assert hit.solid_objects
    for i in hit.solid_objects:
        o = spec.objects[i]
        if not CLASSES[o.cls].lidar_visible:
            assert o.cls == "pallet" and any(np.hypot(o.pose[0] - b[0], o.pose[1] - b[1]) < 0.05 for b in boxes), o
    low = [o for o in spec.objects if o.cls == "pallet" and dist_to_polyline(o.pose[0], o.pose[1], task.route()) < 3.0
           and not any(np.hypot(o.pose[0] - b[0], o.pose[1] - b[1]) < 0.05 for b in boxes)]
    assert low, "no empty pallet near the aisle"


def test_each_world_has_its_hazards():
    def classes(kind):
        spec, _ = gen(kind)
        terr = {z["class"] for z in spec.terrain["zones"]} | {spec.terrain["base"]}
        return terr, {o.cls for o in spec.objects}, spec
    terr, objs, spec = classes("forest")
    assert {"tall_grass", "mud", "dirt"} <= terr and terr & {"deep_mud", "water"}
    assert {"tree", "rock", "log", "bush", "grass_tuft"} <= objs
    kinds = {spec.meshes[o.mesh]["params"].get("kind") for o in spec.objects if o.cls == "tree"}
    assert len(kinds) >= 3
    terr, objs, spec = classes("warehouse")
    assert {"concrete", "spill"} <= terr and {"shelf", "pallet", "box", "wall"} <= objs
    assert spec.terrain["markings"]
    terr, objs, spec = classes("lot")
    assert {"asphalt", "short_grass", "tall_grass", "mud"} <= terr
    assert {"car", "parking_block", "curb", "pole", "tree", "grass_tuft"} <= objs
    assert len(spec.terrain["markings"]) > 50 and not spec.lighting["night"]


def test_dark_lot_is_the_lot_at_night():
    lot, _ = gen("lot")
    dark, _ = gen("dark_lot")
    assert dark.objects == lot.objects and dark.meshes == lot.meshes and dark.terrain == lot.terrain
    assert dark.tasks[0].start == lot.tasks[0].start and dark.tasks[0].waypoints == lot.tasks[0].waypoints
    star = dark.task("dark_lot_star")
    assert star.start[:2] != lot.tasks[0].start[:2] and star.waypoints != lot.tasks[0].waypoints
    L = dark.lighting
    assert L["night"] is True and L["ambient"] < 0.05 and L["flashlight"]["range"] > 0
    poles = [o for o in dark.objects if o.cls == "pole"]
    assert len(L["street_lights"]) == len(poles) >= 4
    for sl in L["street_lights"]:
        d = min(np.hypot(sl["position"][0] - o.pose[0], sl["position"][1] - o.pose[1]) for o in poles)
        assert d < 1.5 and sl["position"][2] > 5.0


def test_check_task_rejects_a_clear_straight_line():
    spec, _ = gen("forest")
    from chungus_bullet.sim.worldspec import Task
    t = Task("x", (-28.0, 28.0, 0.0), ((-27.5, 28.0),))
    chk = check_task(spec, t)
    assert (chk.ok, chk.reason) == (False, "the straight line is clear")


def test_bad_kind_and_seed():
    with pytest.raises(UserError):
        G.generate_world("moon", 0)
    with pytest.raises(UserError):
        G.generate_world("forest", -1)
