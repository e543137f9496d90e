import numpy as np
import pytest

from chungus_bullet.sim import meshes as M
from chungus_bullet.sim.classes import CLASSES
from chungus_bullet.sim.meshparts import entry_key
from chungus_bullet.sim.worldspec import PROCEDURAL_MESHES

LIDAR_PLANE = 0.40   # [m] the 2D LiDAR's scan height


@pytest.mark.parametrize("kind", PROCEDURAL_MESHES)
def test_every_procedural_mesh_builds_with_uvs_texture_and_collision(kind):
    a = M.build_mesh({"procedural": kind, "seed": 5, "params": {}})
    v = np.asarray(a.mesh.vertices)
    f = np.asarray(a.mesh.faces)
    assert len(v) > 0 and len(f) > 0 and f.max() < len(v)
    assert np.isfinite(v).all()
    assert a.uv.shape == (len(v), 2) and (a.uv >= 0).all() and (a.uv <= 1).all()
    tex = a.texture
    assert tex.ndim == 3 and tex.shape[2] == 3 and tex.dtype == np.uint8
    assert tex.reshape(-1, 3).std(0).max() > 3
    assert a.collision, kind
    assert len(a.footprint()) >= 3


@pytest.mark.parametrize("kind", PROCEDURAL_MESHES)
def test_meshes_are_deterministic_per_seed(kind):
    e = {"procedural": kind, "seed": 11, "params": {}}
    a, b = M.build_mesh(e), M.build_mesh(dict(e))
    assert np.array_equal(a.mesh.vertices, b.mesh.vertices)
    assert np.array_equal(a.texture, b.texture)
    assert entry_key(e) == entry_key(dict(e))


def test_seeds_change_natural_shapes():
    for kind in ("tree", "rock", "bush", "log", "car"):
        a = M.build_mesh({"procedural": kind, "seed": 1})
        b = M.build_mesh({"procedural": kind, "seed": 2})
        assert a.mesh.vertices.shape != b.mesh.vertices.shape or not np.allclose(a.mesh.vertices, b.mesh.vertices)


@pytest.mark.parametrize("kind", ["parking_block", "curb", "pallet", "log", "rock"])
def test_low_obstacles_stay_under_the_lidar_plane(kind):
    a = M.build_mesh({"procedural": kind, "seed": 3})
    top = max(p.points()[:, 2].max() for p in a.collision)
    assert 0.05 < top < LIDAR_PLANE, (kind, top)
    assert np.asarray(a.mesh.vertices)[:, 2].max() < LIDAR_PLANE
    assert not CLASSES[kind].lidar_visible


def test_parking_block_and_curb_heights_match_the_classes():
    pb = M.build_mesh({"procedural": "parking_block", "seed": 0})
    assert abs(np.asarray(pb.mesh.vertices)[:, 2].max() - 0.12) < 1e-6
    curb = M.build_mesh({"procedural": "curb", "seed": 0, "params": {"length": 6.0}})
    v = np.asarray(curb.mesh.vertices)
    assert abs(v[:, 2].max() - 0.15) < 1e-6 and abs(v[:, 0].max() - v[:, 0].min() - 6.0) < 0.05


@pytest.mark.parametrize("tree_kind", M.TREE_KINDS)
def test_trees_have_a_trunk_collision_and_a_canopy_above_the_robot(tree_kind):
    a = M.build_mesh({"procedural": "tree", "seed": 2, "params": {"kind": tree_kind}})
    v = np.asarray(a.mesh.vertices)
    assert v[:, 2].max() > 4.0
    (trunk,) = a.collision
    assert trunk.kind == "cylinder" and 0.1 < trunk.radius < 0.5
    # canopy much wider than the trunk
    assert np.abs(v[:, :2]).max() > 3 * trunk.radius
    assert a.texture.shape[1] >= 2 * M.ATLAS_CELL          # bark + leaves in the atlas


def test_grass_patch_is_passable_with_one_collision_box_per_tuft():
    a = M.build_mesh({"procedural": "grass_tuft", "seed": 4, "params": {"size": [3.0, 2.0], "density": 3.0}})
    assert a.passable
    (piece,) = a.collision
    assert piece.kind == "concave"
    tufts = len(piece.vertices) // 8
    assert tufts == 18
    fps = a.piece_footprints()
    assert len(fps) == tufts
    v = np.asarray(a.mesh.vertices)
    assert v[:, 0].min() > -2.0 and v[:, 0].max() < 2.0
    assert v[:, 2].max() > M.ATLAS_CELL * 0 + 0.45     # taller than the LiDAR plane


def test_params_are_honoured():
    s = M.build_mesh({"procedural": "shelf", "seed": 0, "params": {"length": 4.0, "depth": 1.0, "height": 2.0}})
    v = np.asarray(s.mesh.vertices)
    assert abs((v[:, 0].max() - v[:, 0].min()) - 4.0) < 0.1
    assert v[:, 2].max() <= 2.0 + 1e-6
    w = M.build_mesh({"procedural": "wall", "seed": 0, "params": {"length": 12.0, "height": 3.0}})
    assert w.collision[0].half_extents[0] == pytest.approx(6.0)
    c = M.build_mesh({"procedural": "cuboid", "seed": 0, "params": {"size": [1, 2, 3]}})
    assert np.ptp(np.asarray(c.mesh.vertices), axis=0) == pytest.approx([1, 2, 3])


def test_unknown_kind_and_tree_kind():
    with pytest.raises(KeyError):
        M.build_mesh({"procedural": "spaceship"})
    with pytest.raises(ValueError):
        M.build_mesh({"procedural": "tree", "params": {"kind": "palm"}})


@pytest.mark.parametrize("seed", range(12))
def test_rocks_and_logs_stay_low_for_any_seed(seed):
    rock = M.build_mesh({"procedural": "rock", "seed": seed, "params": {"height": 0.32, "radius": 0.55}})
    assert np.asarray(rock.mesh.vertices)[:, 2].max() <= M.ROCK_MAX_HEIGHT + 1e-9
    log = M.build_mesh({"procedural": "log", "seed": seed, "params": {"radius": 0.17}})
    assert np.asarray(log.mesh.vertices)[:, 2].max() < LIDAR_PLANE


@pytest.mark.parametrize("kind", PROCEDURAL_MESHES)
def test_closed_parts_face_outwards(kind):
    """The renderer culls back faces: a closed part wound inside out shows what lies behind its
    near side (a parking block's near half read as the ground under it, cars looked hollow)."""
    import trimesh

    for seed in (1, 5):
        a = M.build_mesh({"procedural": kind, "seed": seed, "params": {}})
        merged = trimesh.Trimesh(np.asarray(a.mesh.vertices), np.asarray(a.mesh.faces), process=True)
        closed = merged.split(only_watertight=True)
        for part in closed:
            assert part.volume > 0, f"{kind} seed {seed}: a closed part of volume {part.volume:.4f} is inside out"
        if kind in ("parking_block", "car", "box", "cuboid"):
            assert len(closed) > 0, kind


def test_an_inside_out_mesh_file_is_turned_outwards(tmp_path):
    import trimesh

    box = trimesh.creation.box((1.0, 0.5, 0.3))
    inside_out = trimesh.Trimesh(box.vertices, box.faces[:, ::-1], process=False)
    assert inside_out.volume < 0
    for name, mesh in (("in.obj", inside_out), ("out.obj", box)):
        path = tmp_path / name
        mesh.export(path)
        a = M.load_file_mesh(path)
        merged = trimesh.Trimesh(np.asarray(a.mesh.vertices), np.asarray(a.mesh.faces), process=True)
        assert merged.volume > 0, name
