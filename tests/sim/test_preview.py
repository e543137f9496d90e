from pathlib import Path

import cv2
import numpy as np
import pytest

from chungus_bullet.sim import preview as PV
from chungus_bullet.sim.generate import generate_world

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def warehouse():
    return generate_world("warehouse", 0, return_checks=True)


def test_map_has_both_panels_routes_and_legend(warehouse):
    spec, checks = warehouse
    img = PV.render_map(spec, checks=checks)
    assert img.ndim == 3 and img.dtype == np.uint8
    h, w, _ = img.shape
    assert w > 2 * 300 and h > 300
    # the route colour of the first task and the object colours appear
    route = np.array(PV.ROUTE_COLOURS[0])
    assert (np.abs(img.astype(int) - route).sum(-1) < 30).sum() > 200
    shelf = np.array(PV.CLASS_COLOURS["shelf"])
    assert (np.abs(img.astype(int) - shelf).sum(-1) < 10).sum() > 500
    # the two panels differ (classes vs traversability)
    mid = w // 2
    assert np.abs(img[40:300, 10:mid - 10].astype(int) - img[40:300, mid + 10:w - 10][:, : mid - 20].astype(int)).mean() > 10


def test_write_preview_map_only(tmp_path, warehouse):
    spec, _ = warehouse
    files = PV.write_preview(spec, tmp_path, views=False)
    assert [f.name for f in files] == ["warehouse_map.png"]
    img = cv2.imread(str(files[0]))
    assert img is not None and img.std() > 20


def test_start_view_panel_layout():
    class Frame:
        rgb = np.zeros((240, 424, 3), np.uint8)
        depth = np.linspace(0.2, 20, 240 * 424, dtype=np.float32).reshape(240, 424)
        sky = np.zeros((240, 424), bool)
        traversability = np.ones((240, 424), np.float32)
    img = PV.render_start_view(Frame(), "x")
    assert img.shape == (240 + 22, 3 * 424 + 8, 3)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["forest", "warehouse", "lot", "dark_lot"])
def test_write_preview_with_start_views(tmp_path, name):
    from chungus_bullet.sim.worldspec import load_world

    spec = load_world(ROOT / "worlds" / f"{name}.json")
    files = PV.write_preview(spec, tmp_path)
    assert len(files) == 1 + len(spec.tasks)
    for f in files[1:]:
        img = cv2.imread(str(f))
        rgb = img[22:, :424]
        assert rgb.shape[0] == 240
        # plausible, not flat: texture and structure in the camera image
        assert rgb.reshape(-1, 3).std(0).max() > (3 if name == "dark_lot" else 12)
