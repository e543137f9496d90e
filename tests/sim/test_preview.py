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


def test_start_view_panels_show_the_frame():
    """RGB | 4 px white | depth (turbo, 0..15 m, sky black) | 4 px white | traversability (red 0,
    yellow 0.5, green 1; sky grey-blue) under a 22 px white caption row."""
    class Frame:
        rgb = np.full((240, 424, 3), (10, 20, 30), np.uint8)
        depth = np.full((240, 424), 7.5, np.float32)
        sky = np.zeros((240, 424), bool)
        traversability = np.ones((240, 424), np.float32)
    Frame.sky[:40] = True
    Frame.depth[200:] = 30.0                              # beyond 15 m: the top of the colour map
    Frame.traversability[:, :100] = 0.0
    Frame.traversability[:, 100:200] = 0.5
    img = PV.render_start_view(Frame(), "x")
    assert img.shape == (240 + 22, 3 * 424 + 8, 3)
    body = img[22:]
    rgb, dep, trv = body[:, :424], body[:, 428:852], body[:, 856:]
    assert (rgb == (10, 20, 30)).all()
    assert (body[:, 424:428] == 255).all() and (body[:, 852:856] == 255).all()
    assert (dep[:40] == 0).all()                                          # the sky
    turbo = lambda v: cv2.applyColorMap(np.array([[v]], np.uint8), cv2.COLORMAP_TURBO)[0, 0, ::-1]
    assert (dep[100] == turbo(127)).all() and (dep[220] == turbo(255)).all()    # 7.5 m is half way
    assert (trv[:40] == (40, 40, 60)).all()
    assert (trv[100, :100] == (170, 20, 20)).all() and (trv[100, 100:200] == (240, 210, 40)).all()
    assert (trv[100, 200:] == (30, 160, 60)).all()
    cap = img[:22]
    assert (cap > 200).mean() > 0.8 and (cap < 60).any()                  # black captions on white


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
