"""The world loader's errors reach the user as exit 2 and exactly one line (through the CLI)."""
import json
from pathlib import Path

import pytest

from chungus_bullet.cli import main
from chungus_bullet.errors import WorldSpecError
from chungus_bullet.sim.worldspec import dumps_world, load_world, save_world

ROOT = Path(__file__).resolve().parents[2]


def _valid():
    return json.loads((ROOT / "worlds" / "warehouse.json").read_text())


def _run(capsys, path, tmp_path):
    code = main(["worlds", "preview", str(path), "-o", str(tmp_path / "out"), "--no-views"])
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    return code, err


def _write(tmp_path, data, name="w.json"):
    p = tmp_path / name
    p.write_text(data if isinstance(data, str) else json.dumps(data))
    return p


def test_malformed_json(tmp_path, capsys):
    code, err = _run(capsys, _write(tmp_path, '{"schema_version": 1, "name": '), tmp_path)
    assert code == 2 and len(err) == 1 and "not valid JSON" in err[0] and err[0].startswith("error:")


def test_unknown_version(tmp_path, capsys):
    d = _valid()
    d["schema_version"] = 99
    code, err = _run(capsys, _write(tmp_path, d), tmp_path)
    assert code == 2 and len(err) == 1 and "unknown schema_version 99" in err[0]


def test_missing_version(tmp_path, capsys):
    d = _valid()
    del d["schema_version"]
    code, err = _run(capsys, _write(tmp_path, d), tmp_path)
    assert code == 2 and len(err) == 1 and "schema_version" in err[0]


@pytest.mark.parametrize("where", ["object", "zone"])
def test_unknown_class(tmp_path, capsys, where):
    d = _valid()
    if where == "object":
        d["objects"][3]["class"] = "unicorn"
    else:
        d["terrain"]["zones"][0]["class"] = "lava"
    code, err = _run(capsys, _write(tmp_path, d), tmp_path)
    assert code == 2 and len(err) == 1 and "unknown" in err[0] and ("unicorn" in err[0] or "lava" in err[0])


@pytest.mark.parametrize("rel", ["../outside.obj", "meshes/../../outside.obj", "/etc/passwd"])
def test_mesh_path_leaving_the_folder(tmp_path, capsys, rel):
    world_dir = tmp_path / "world"
    world_dir.mkdir()
    (tmp_path / "outside.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    d = _valid()
    d["meshes"]["evil"] = {"file": rel}
    code, err = _run(capsys, _write(world_dir, d), tmp_path)
    assert code == 2 and len(err) == 1
    assert "leaves the world's folder" in err[0] or "must be relative" in err[0]


def test_mesh_file_inside_the_folder_is_accepted(tmp_path):
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "tri.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    d = _valid()
    d["meshes"]["tri"] = {"file": "meshes/tri.obj"}
    spec = load_world(_write(tmp_path, d))
    assert spec.mesh_path("tri") == tmp_path / "meshes" / "tri.obj"


def test_unknown_mesh_reference_and_bad_kind(tmp_path):
    d = _valid()
    d["objects"][0]["mesh"] = "ghost"
    with pytest.raises(WorldSpecError, match="ghost"):
        load_world(_write(tmp_path, d))
    d = _valid()
    d["kind"] = "moon"
    with pytest.raises(WorldSpecError, match="unknown kind"):
        load_world(_write(tmp_path, d, "k.json"))


def test_save_world_is_canonical(tmp_path):
    spec = load_world(ROOT / "worlds" / "forest.json")
    a = save_world(spec, tmp_path / "a.json").read_text()
    b = save_world(load_world(tmp_path / "a.json"), tmp_path / "b.json").read_text()
    assert a == b == dumps_world(spec) == (ROOT / "worlds" / "forest.json").read_text()


@pytest.mark.parametrize("change,message", [
    (lambda d: d["objects"][0].update(pose=[5000.0, -3000.0, 0.0, 0.0]), "objects[0].pose: (5000, -3000) lies outside"),
    (lambda d: d["objects"][0].update(scale=1e9), "objects[0].scale: expected at most 100"),
    (lambda d: d["tasks"][0].update(waypoints=[[500.0, 500.0]]), "tasks[0].waypoints[0]: (500, 500) lies outside"),
    (lambda d: d["tasks"][0].update(start=[-80.0, 0.0, 0.0]), "tasks[0].start: (-80, 0) lies outside"),
])
def test_objects_and_tasks_far_outside_the_world_are_refused(change, message):
    from chungus_bullet.errors import UserError
    from chungus_bullet.sim.worldspec import spec_from_dict

    from ..nav.worlds import corridor_world
    d = corridor_world()
    change(d)
    with pytest.raises(UserError) as e:
        spec_from_dict(d, base_dir=".", source="w")
    assert message in str(e.value)
