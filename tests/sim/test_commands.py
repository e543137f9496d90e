
import pytest

from chungus_bullet.cli import main
from chungus_bullet.sim.generate import generate_world
from chungus_bullet.sim.worldspec import dumps_world, load_world


def _err_lines(capsys):
    err = capsys.readouterr().err
    return [line for line in err.splitlines() if line.strip()]


def test_generate_writes_a_checked_world(tmp_path, capsys):
    out = tmp_path / "sub" / "w.json"
    assert main(["worlds", "generate", "--kind", "warehouse", "--seed", "3", "-o", str(out)]) == 0
    spec = load_world(out)
    assert spec.kind == "warehouse" and spec.seed == 3
    assert out.read_text() == dumps_world(generate_world("warehouse", 3))
    text = capsys.readouterr().out
    assert "task warehouse" in text and "straight line hits" in text


@pytest.mark.parametrize("argv, needle", [
    (["--kind", "moon", "--seed", "0"], "unknown world kind"),
    (["--kind", "forest", "--seed", "-2"], "non-negative"),
])
def test_generate_bad_input_is_one_error_line(tmp_path, capsys, argv, needle):
    code = main(["worlds", "generate", *argv, "-o", str(tmp_path / "w.json")])
    lines = _err_lines(capsys)
    assert code == 2 and len(lines) == 1 and lines[0].startswith("error:") and needle in lines[0]
    assert not (tmp_path / "w.json").exists()


def test_generate_into_a_folder_is_an_error(tmp_path, capsys):
    assert main(["worlds", "generate", "--kind", "lot", "-o", str(tmp_path)]) == 2
    assert len(_err_lines(capsys)) == 1


def test_preview_map_only(tmp_path, capsys):
    world = tmp_path / "w.json"
    assert main(["worlds", "generate", "--kind", "warehouse", "--seed", "0", "-o", str(world)]) == 0
    out = tmp_path / "prev"
    assert main(["worlds", "preview", str(world), "-o", str(out), "--no-views"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["warehouse_map.png"]          # no start views
    # the map the preview module draws for that world, pixel for pixel
    import cv2

    from chungus_bullet.sim.preview import write_preview
    direct = write_preview(load_world(world), tmp_path / "direct", views=False)[0]
    a, b = cv2.imread(str(out / "warehouse_map.png")), cv2.imread(str(direct))
    assert a is not None and a.shape == b.shape and (a == b).all() and a.std() > 20


def test_preview_missing_world_is_one_error_line(tmp_path, capsys):
    code = main(["worlds", "preview", str(tmp_path / "nope.json"), "-o", str(tmp_path / "o")])
    lines = _err_lines(capsys)
    assert code == 2 and len(lines) == 1 and "no such world file" in lines[0]


def test_worlds_without_action_prints_help(capsys):
    assert main(["worlds"]) == 2
