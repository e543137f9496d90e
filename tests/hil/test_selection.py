import numpy as np
import pytest

from chungus_bullet.errors import UserError
from chungus_bullet.hil.selection import SelectionConfig, segment_map, select_cross, select_intra, valid_mask

from .conftest import H, W, scene


def _novelty(seed):
    return np.random.default_rng(seed).random((H, W)).astype(np.float32)


def test_valid_mask_excludes_sky_and_border():
    _, _, sky, _ = scene(0)
    m = valid_mask((H, W), sky, margin=8)
    assert not m[sky].any()
    assert not m[:8].any() and not m[-8:].any() and not m[:, :8].any() and not m[:, -8:].any()
    assert m[200, 200]


@pytest.mark.parametrize("strategy", ["random", "smart", "manual"])
def test_random_intra_pairs_are_valid_far_apart_and_on_different_segments(strategy):
    _, _, sky, seg = scene(1)
    m = valid_mask((H, W), sky, 8)
    rng = np.random.default_rng(0)
    for _ in range(200):
        xa, ya, xb, yb = select_intra(strategy, rng, m, novelty=_novelty(0), segments=seg, min_distance=40)
        assert m[ya, xa] and m[yb, xb]
        assert (xa - xb) ** 2 + (ya - yb) ** 2 >= 40 ** 2
        assert seg[ya, xa] != seg[yb, xb]


def test_intra_without_segments_keeps_distance_and_relaxes_when_needed():
    m = np.zeros((H, W), bool)
    m[100:110, 100:110] = True          # a tiny valid patch: no pixel 40 px away exists
    rng = np.random.default_rng(1)
    xa, ya, xb, yb = select_intra("random", rng, m, min_distance=40)
    assert m[ya, xa] and m[yb, xb] and (xa, ya) != (xb, yb)


def test_smart_both_intra_is_highest_vs_lowest_error():
    _, _, sky, _ = scene(2)
    m = valid_mask((H, W), sky, 8)
    nov = _novelty(3)
    nov[~m] = 10.0                      # the sky has the highest error: must never be picked
    xa, ya, xb, yb = select_intra("smart-both", np.random.default_rng(0), m, novelty=nov, min_distance=40)
    assert nov[ya, xa] == nov[m].max()
    far = m.copy()
    yy, xx = np.ogrid[:H, :W]
    far &= (xx - xa) ** 2 + (yy - ya) ** 2 >= 40 ** 2
    assert nov[yb, xb] == nov[far].min()


def test_smart_both_skips_a_minimum_next_to_the_maximum():
    """The lowest-error pixel is searched among the pixels at least min_distance from the highest:
    a planted minimum 10 px from the maximum is passed over for the far one."""
    m = valid_mask((H, W), None, 16)
    nov = np.full((H, W), 0.5, np.float32)
    nov[100, 200] = 1.0                 # the highest
    nov[100, 210] = 0.0                 # the lowest, too close
    nov[180, 60] = 0.1                  # the lowest 40 px or more away
    xa, ya, xb, yb = select_intra("smart-both", np.random.default_rng(0), m, novelty=nov, min_distance=40)
    assert (xa, ya, xb, yb) == (200, 100, 60, 180)
    # no pixel that far in a 20 x 20 patch (its diagonal is 27 px): the distance halves to 20 px
    small = np.zeros((H, W), bool)
    small[100:120, 200:220] = True
    nov[101, 201] = 0.05                # 1.4 px away: too close at 20 px too
    nov[115, 215] = 0.2                 # 21 px away
    xa, ya, xb, yb = select_intra("smart-both", np.random.default_rng(0), small, novelty=nov, min_distance=40)
    assert (xa, ya, xb, yb) == (200, 100, 215, 115)


@pytest.mark.parametrize("strategy", ["smart", "smart-both"])
def test_smart_cross_is_new_highest_vs_old_lowest(strategy):
    _, _, sky_new, _ = scene(0)
    _, _, sky_old, _ = scene(1)
    mn, mo = valid_mask((H, W), sky_new, 8), valid_mask((H, W), sky_old, 8)
    nn, no = _novelty(5), _novelty(6)
    nn[~mn] = 99.0
    no[~mo] = -1.0
    xn, yn, xo, yo = select_cross(strategy, np.random.default_rng(0), mn, mo, nn, no)
    assert nn[yn, xn] == nn[mn].max() and mn[yn, xn]
    assert no[yo, xo] == no[mo].min() and mo[yo, xo]


def test_random_cross_is_uniform_over_valid_pixels():
    _, _, sky, _ = scene(0)
    m = valid_mask((H, W), sky, 8)
    rng = np.random.default_rng(0)
    xs = []
    for _ in range(300):
        xn, yn, xo, yo = select_cross("random", rng, m, m)
        assert m[yn, xn] and m[yo, xo]
        xs.append(xn)
    assert np.std(xs) > 60        # spread over the image, not stuck on one pixel


def test_bad_strategy_is_a_user_error():
    with pytest.raises(UserError):
        SelectionConfig("clever")


def test_segment_map_splits_ground_by_class():
    seg = np.zeros((4, 4), np.int32)
    cls = np.array([[0, 0, 4, 4]] * 4, np.uint8)
    s = segment_map(seg, cls)
    assert s[0, 0] != s[0, 3] and s[0, 0] == s[1, 1]


def test_unfamiliar_blob_and_pair():
    """A near blob the head cannot vouch for but calls ground triggers the ask; the pair is its
    innermost pixel against a familiar near pixel. Far, small or already-obstacle blobs do not."""
    from chungus_bullet.hil.selection import UNFAMILIAR_MIN_PIXELS, select_unfamiliar, unfamiliar_blob

    h, w = 240, 424
    mask = valid_mask((h, w), None, 16)
    fam = np.ones((h, w), np.float32)
    fam[150:200, 100:200] = 0.0                       # 50 x 100 px: a block nobody labelled
    trav = np.full((h, w), 0.9, np.float32)           # ... that the head calls ground
    depth = np.full((h, w), 2.0, np.float32)
    blob = unfamiliar_blob(fam, trav, mask, depth)
    assert blob is not None and blob.sum() == 50 * 100
    xa, ya, xb, yb = select_unfamiliar(np.random.default_rng(0), mask, blob, fam, depth)
    assert 170 <= ya <= 180 and 140 <= xa <= 160      # its centre, not its border
    assert fam[yb, xb] == 1.0 and (xa - xb) ** 2 + (ya - yb) ** 2 >= 40 ** 2
    assert unfamiliar_blob(fam, trav, mask, np.full((h, w), 5.0, np.float32)) is None   # far away
    assert unfamiliar_blob(fam, np.full((h, w), 0.1, np.float32), mask, depth) is None  # already an obstacle
    small = np.ones((h, w), np.float32)
    small[150:160, 100:110] = 0.0
    assert unfamiliar_blob(small, trav, mask, depth) is None                           # too small
    assert UNFAMILIAR_MIN_PIXELS > 100
    assert unfamiliar_blob(None, trav, mask, depth) is None                            # untrained head


def test_select_target_snaps_to_the_target_and_pairs_it_with_free_ground():
    from chungus_bullet.hil.selection import FREE_ABOVE, select_target
    rng = np.random.default_rng(0)
    mask = np.ones((240, 424), bool)
    mask[:60] = False                               # sky
    trav = np.full(mask.shape, 0.9, np.float32)
    trav[100:120, 300:320] = 0.05
    xa, ya, xb, yb = select_target(rng, mask, trav, (310.2, 110.7))
    assert (xa, ya) == (310, 111)
    assert trav[yb, xb] > FREE_ABOVE and (xb - xa) ** 2 + (yb - ya) ** 2 >= 40 ** 2
    assert select_target(rng, mask, trav, (200.0, 56.0))[:2] == (200, 60)    # just above: snapped down
    assert select_target(rng, mask, trav, (200.0, 20.0)) is None               # in the sky
    assert select_target(rng, mask, trav, (-50.0, 100.0)) is None              # off the image


def test_the_blob_is_the_largest_connected_one_and_min_pixels_is_inclusive():
    from chungus_bullet.hil.selection import unfamiliar_blob

    h, w = 240, 424
    mask = valid_mask((h, w), None, 16)
    trav = np.full((h, w), 0.9, np.float32)
    fam = np.ones((h, w), np.float32)
    fam[100:110, 100:110] = 0.0                       # 100 px
    fam[100:104, 200:205] = 0.0                       # 20 px, apart from it
    blob = unfamiliar_blob(fam, trav, mask, None, min_pixels=100)
    assert blob is not None and blob.sum() == 100 and blob[105, 105] and not blob[102, 202]
    fam[100:110, 100:110] = 1.0
    fam[100:110, 100:105] = 0.0                       # blobs of 50, 20 and 20 px (90 in all): none of 60
    fam[150:154, 300:305] = 0.0
    assert unfamiliar_blob(fam, trav, mask, None, min_pixels=60) is None
    assert unfamiliar_blob(fam, trav, mask, None, min_pixels=50).sum() == 50


def test_selection_config_bounds():
    assert SelectionConfig(margin=0, min_distance=0.0).min_distance == 0.0
    assert SelectionConfig(min_distance=0.5).min_distance == 0.5
    for bad in ({"margin": -1}, {"min_distance": -0.5}):
        with pytest.raises(UserError):
            SelectionConfig(**bad)
