from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from chungus_bullet.sim import world as W
from chungus_bullet.sim.worldspec import load_world

from .test_planner import field_spec

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture()
def client():
    c = p.connect(p.DIRECT)
    yield c
    p.disconnect(c)


def _small_spec():
    meshes = {
        "pb": {"procedural": "parking_block", "seed": 0},
        "tree": {"procedural": "tree", "seed": 1, "params": {"kind": "oak"}},
        "grass": {"procedural": "grass_tuft", "seed": 2, "params": {"size": [2.0, 2.0], "density": 4.0}},
    }
    objects = [
        {"class": "parking_block", "mesh": "pb", "pose": [2.0, 0.0, 0.0, 1.5707963], "scale": 1.0},
        {"class": "parking_block", "mesh": "pb", "pose": [2.0, 4.0, 0.0, 1.5707963], "scale": 1.0},
        {"class": "tree", "mesh": "tree", "pose": [-4.0, 4.0, 0.0, 0.3], "scale": 1.2},
        {"class": "grass_tuft", "mesh": "grass", "pose": [-4.0, -4.0, 0.0, 0.0], "scale": 1.0},
    ]
    zones = [{"class": "asphalt", "shape": "rect", "center": [3, 0], "size": [6, 20]},
             {"class": "tall_grass", "shape": "rect", "center": [-4, -4], "size": [2, 2]}]
    marks = [{"shape": "polyline", "points": [[1, -9], [1, 9]], "width": 0.1, "color": [1, 1, 1]}]
    return field_spec(objects, zones=zones, meshes=meshes, markings=marks)


def _ray(c, a, b):
    return p.rayTest(a, b, physicsClientId=c)[0][0]


def test_build_world_handle(client, tmp_path):
    spec = _small_spec()
    h = W.build_world(client, spec, cache_dir=tmp_path)
    assert len(h.object_uids) == len(spec.objects)
    assert [h.body_class[u] for u in h.object_uids] == [o.cls for o in spec.objects]
    assert set(h.ground_uids).isdisjoint(h.object_uids)
    assert all(h.body_class[u] == "ground" for u in h.ground_uids)
    nx, ny, _, _ = W.tile_grid(spec)
    assert len(h.ground_uids) == nx * ny + 4            # tiles + skirt
    grass_uid = h.object_uids[3]
    assert h.passable_uids == [grass_uid]
    assert grass_uid not in h.solid_uids and h.object_uids[0] in h.solid_uids
    assert h.class_id(h.object_uids[0]) == 28 and h.class_id(h.ground_uids[0]) is None
    assert h.terrain.class_at(np.array([3.0]), np.array([0.0]))[0] == 0      # asphalt
    # body poses follow the spec
    pos, orn = p.getBasePositionAndOrientation(h.object_uids[2], physicsClientId=client)
    assert np.allclose(pos, (-4, 4, 0))
    assert p.getEulerFromQuaternion(orn)[2] == pytest.approx(0.3, abs=1e-5)


def test_collision_low_obstacles_are_below_the_lidar_plane_and_grass_is_hit(client, tmp_path):
    spec = _small_spec()
    h = W.build_world(client, spec, cache_dir=tmp_path)
    pb, grass = h.object_uids[0], h.object_uids[3]
    assert _ray(client, (-1, 0, 0.06), (5, 0, 0.06)) == pb          # wheel height: hit
    assert _ray(client, (-1, 0, 0.40), (5, 0, 0.40)) == -1          # LiDAR plane: over it
    assert _ray(client, (-8, -4, 0.40), (0, -4, 0.40)) == grass     # tall grass is a wall to rays
    assert _ray(client, (-8, 4, 1.0), (0, 4, 1.0)) == h.object_uids[2]   # tree trunk
    assert _ray(client, (0, 0, 1.0), (0, 0, -1.0)) == h.ground_uids[0]   # ground collision (z = 0)
    hit = p.rayTest((0, 0, 1.0), (0, 0, -1.0), physicsClientId=client)[0]
    assert hit[3][2] == pytest.approx(0.0, abs=1e-4)


def test_shapes_are_shared_and_assets_cached(client, tmp_path):
    spec = _small_spec()
    W.build_world(client, spec, cache_dir=tmp_path)
    objs = sorted((tmp_path / W.BUILD_VERSION / "meshes").glob("*.obj"))
    assert len(objs) == 3                                # one per mesh, not per object
    tiles = list((tmp_path / W.BUILD_VERSION / "ground").glob("*/tile_*.obj"))
    assert len(tiles) == W.tile_grid(spec)[0] * W.tile_grid(spec)[1]
    stamp = {f: f.stat().st_mtime_ns for f in objs + tiles}
    c2 = p.connect(p.DIRECT)
    try:
        W.build_world(c2, spec, cache_dir=tmp_path)
    finally:
        p.disconnect(c2)
    assert {f: f.stat().st_mtime_ns for f in objs + tiles} == stamp      # reused, not rewritten


def test_ground_texture_shows_terrain_and_markings():
    spec = _small_spec()
    from chungus_bullet.sim import textures as T
    from chungus_bullet.sim.worldspec import TerrainMap

    terrain = TerrainMap(spec)
    rng = np.random.default_rng(0)
    palette = {0: T.material("asphalt", 256, 0), 4: T.material("short_grass", 256, 0),
               5: T.material("tall_grass", 256, 0)}
    fields = {k: T.periodic_noise((64, 64), rng).astype(np.float32) for k in ("warp_x", "warp_y", "tint", "hue", "wear")}
    nx, ny, tw, th = W.tile_grid(spec)
    # tile (1, 1) spans x in [0, 10], y in [0, 10]: asphalt (x < 6), grass beyond, a white line at x = 1
    img = W.paint_ground(spec, terrain, 1, 1, palette, fields)
    n = img.shape[0]
    col = lambda x: int(round((x - 0.0) / tw * (n - 1)))            # noqa: E731
    asphalt = img[:, col(3.0)].astype(float).mean(0)
    grass = img[:, col(8.0)].astype(float).mean(0)
    line = img[:, col(1.0)].astype(float).mean(0)
    assert grass[1] > grass[0] + 15 and asphalt.mean() < 110
    assert line.mean() > asphalt.mean() + 60
    assert img.reshape(-1, 3).std(0).max() > 10


@pytest.mark.parametrize("name", ["lot", *(pytest.param(n, marks=pytest.mark.slow) for n in ("forest", "warehouse", "dark_lot"))])
def test_presets_build_the_same_bodies_from_a_warm_cache(client, name, tmp_path_factory):
    """The load time from a warm cache is benchmarks/bench_sim.py's ("load s"); here what it builds."""
    spec = load_world(ROOT / "worlds" / f"{name}.json")
    cache = W.default_cache_dir()
    c0 = p.connect(p.DIRECT)
    try:
        first = W.build_world(c0, spec, cache_dir=cache)         # warm the cache (no-op when warm)
        first_classes = sorted(first.body_class.values())
    finally:
        p.disconnect(c0)
    h = W.build_world(client, spec, cache_dir=cache)
    n = len(h.body_class)
    assert 60 <= n <= 260, n
    assert sorted(h.body_class.values()) == first_classes


def test_same_world_gives_the_same_first_camera_frame(tmp_path):
    from chungus_bullet.sim.generate import generate_world
    from chungus_bullet.sim.simulator import SimConfig, Simulator

    frames = []
    for _ in range(2):
        spec = generate_world("warehouse", 0)
        with Simulator(spec, SimConfig(renderer="auto")) as sim:
            frames.append(sim.camera())
    a, b = frames
    assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.depth, b.depth)
    assert np.array_equal(a.class_ids, b.class_ids)
    assert a.rgb.reshape(-1, 3).std(0).max() > 10


def test_a_mesh_file_from_the_world_folder_is_built(client, tmp_path):
    import json

    from chungus_bullet.sim.worldspec import load_world as lw

    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "tet.obj").write_text(
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    d = json.loads(json.dumps(field_spec().to_dict()))
    d["meshes"] = {"tet": {"file": "meshes/tet.obj"}}
    d["objects"] = [{"class": "rock", "mesh": "tet", "pose": [2.0, 0.0, 0.0, 0.0], "scale": 0.5}]
    (tmp_path / "w.json").write_text(json.dumps(d))
    spec = lw(tmp_path / "w.json")
    h = W.build_world(client, spec, cache_dir=tmp_path / "cache")
    (uid,) = h.object_uids
    assert h.body_class[uid] == "rock" and uid in h.solid_uids
    assert _ray(client, (1.0, 0.1, 0.1), (3.0, 0.1, 0.1)) == uid


def test_class_at_one_point_is_the_array_lookup():
    """class_at has a fast path for one (x, y) (the traction lookup of every physics step); it must
    give the array path's class everywhere, off the bounds (the edge cell) and on cell edges."""
    from chungus_bullet.sim.worldspec import TerrainMap

    terrain = TerrainMap(load_world(Path(__file__).resolve().parents[2] / "worlds" / "lot.json"))
    rng = np.random.default_rng(0)
    xs = rng.uniform(terrain.xmin - 3, terrain.xmax + 3, 3000)
    ys = rng.uniform(terrain.ymin - 3, terrain.ymax + 3, 3000)
    r = terrain.resolution
    xs = np.concatenate([xs, terrain.xmin + r * np.arange(-2, 5), [terrain.xmax, terrain.xmin - 1e-12]])
    ys = np.concatenate([ys, terrain.ymin + r * np.arange(-2, 5), [terrain.ymax, 0.0]])
    want = terrain.class_at(xs, ys)
    got = np.array([terrain.class_at(float(x), float(y)) for x, y in zip(xs, ys)])
    assert np.array_equal(got, want)
    assert terrain.class_at(np.float64(xs[0]), ys[0]) == want[0]
