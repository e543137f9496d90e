"""The terrain-change trigger's pixel choice (hil/terrain.py) on synthetic features."""
import numpy as np

from chungus_bullet.hil.terrain import AHEAD, REF, terrain_change

H, W = 240, 320


def _route(n=33):
    """A route straight ahead: 0-4 m along, its pixels up the image's middle column (bottom =
    near), as a level camera sees flat ground."""
    along = np.linspace(0.0, 4.0, n)
    y = np.where(along >= 0.6, H - 1 - (along - 0.6) * 40.0, np.nan)   # nearer than 0.6 m: out of view
    pix = np.stack([np.full(n, W / 2.0), y], 1)
    return pix, along


def _features(water_rows: slice | None):
    """features_at over an image whose rows `water_rows` are another terrain (orthogonal feature)."""
    kind = np.zeros((H, W), int)
    if water_rows is not None:
        kind[water_rows] = 1
    eye = np.eye(4)

    def features_at(pts):
        xi = np.clip(np.rint(pts[:, 0]).astype(int), 0, W - 1)
        yi = np.clip(np.rint(pts[:, 1]).astype(int), 0, H - 1)
        return eye[kind[yi, xi]] + 0.01 * np.sin(xi + yi)[:, None]
    return features_at


def test_the_first_new_terrain_ahead_is_asked_against_the_ground_right_ahead():
    pix, along = _route()
    valid = np.ones((H, W), bool)
    trav = np.full((H, W), 0.9, np.float32)
    water = slice(100, 130)                                   # 2.1-2.9 m along
    got = terrain_change(_features(water), pix, along, valid, trav)
    assert got is not None
    k, (xa, ya, xb, yb) = got
    assert water.start <= ya < water.stop                     # on the new terrain ...
    assert AHEAD[0] <= along[k] <= AHEAD[1]
    inside = [i for i in range(len(along)) if along[i] >= AHEAD[0]
              and water.start + 4 <= round(pix[i, 1]) < water.stop - 4]
    assert k <= min(inside)                                   # ... at the nearest route point on it
    ref_along = along[np.nanargmin(np.abs(pix[:, 1] - yb))]
    assert REF[0] <= ref_along < REF[1]                       # against the ground right ahead
    assert abs(ya - yb) >= 20


def test_no_ask_on_one_terrain_or_where_the_head_already_calls_it_an_obstacle():
    pix, along = _route()
    valid = np.ones((H, W), bool)
    trav = np.full((H, W), 0.9, np.float32)
    assert terrain_change(_features(None), pix, along, valid, trav) is None
    low = trav.copy()
    low[100:130] = 0.1                                        # the head ranks the water low already
    assert terrain_change(_features(slice(100, 130)), pix, along, valid, low) is None


def test_no_ask_without_the_ground_right_ahead_in_view():
    pix, along = _route()
    trav = np.full((H, W), 0.9, np.float32)
    valid = np.ones((H, W), bool)
    valid[200:] = False                                       # the near ground is unpickable (dark)
    assert terrain_change(_features(slice(100, 130)), pix, along, valid, trav) is None
    pix2 = pix.copy()
    pix2[along < REF[1]] = np.nan                             # or out of view
    assert terrain_change(_features(slice(100, 130)), pix2, along, np.ones((H, W), bool), trav) is None


def test_ground_answered_equal_once_does_not_fire_again():
    """`memory` (the patches of terrain asks answered "equal"): terrain whose features are in it
    counts as the ground; other new terrain still fires."""
    from chungus_bullet.hil.terrain import patch_features
    pix, along = _route()
    valid = np.ones((H, W), bool)
    trav = np.full((H, W), 0.9, np.float32)
    feats = _features(slice(100, 130))
    k, (xa, ya, _, _) = terrain_change(feats, pix, along, valid, trav)
    mem = patch_features(feats, (xa, ya), valid)
    assert mem.shape == (9, 4) and np.allclose(np.linalg.norm(mem, axis=1), 1.0)
    assert terrain_change(feats, pix, along, valid, trav, memory=mem) is None
    other = np.eye(4)[[2]]                                    # a memory of some other terrain
    assert terrain_change(feats, pix, along, valid, trav, memory=other) is not None
