import numpy as np
import pytest

from chungus_bullet.perception.visibility import FLOOR, brightness_threshold, frame_visible, visible_mask

NIGHT = (0.04, 0.03)      # the dark lot's sensor: shot, read_std
DAY = (0.004, 0.004)


def _night(h=120, w=200, seed=0, lit_level=70.0):
    """Sensor noise around black (read noise ~8/255) with a lit disc."""
    rng = np.random.default_rng(seed)
    img = np.clip(rng.normal(4.0, 8.0, (h, w, 3)), 0, 255)
    yy, xx = np.mgrid[:h, :w]
    lit = (yy - 80) ** 2 + (xx - 100) ** 2 < 40 ** 2
    img[lit] = np.clip(rng.normal(lit_level, 12.0, (int(lit.sum()), 3)), 0, 255)
    return img.astype(np.uint8), lit


def test_threshold_is_min_snr_noise_stds():
    for noise in (NIGHT, DAY):
        L = brightness_threshold(noise, 2.0)
        assert L / np.sqrt(noise[0] * L + noise[1] ** 2) == pytest.approx(2.0, rel=1e-6) or L == FLOOR
    assert brightness_threshold(NIGHT) == pytest.approx(0.056, abs=0.001)
    assert brightness_threshold(NIGHT, 2.0) == pytest.approx(0.18, abs=0.005)
    assert brightness_threshold(DAY) == FLOOR                 # 0.010 < the floor
    assert brightness_threshold(DAY, 2.0) == FLOOR            # 0.019
    assert brightness_threshold((0.0, 0.0)) == FLOOR
    assert brightness_threshold(NIGHT, 0.0) == 0.0


def test_unlit_noise_and_the_dim_fringe_are_not_visible_lit_ground_is():
    img, lit = _night()
    vis = visible_mask(img, NIGHT)
    inner = np.zeros_like(lit)
    inner[60:100, 85:115] = True                               # well inside the lit disc
    assert vis[inner].all()
    assert not vis[:15, :40].any()                             # the unlit corner, noise and all
    dim, _ = _night(lit_level=30.0)                            # a dim pool: 0.12
    assert visible_mask(dim, NIGHT)[inner].all()
    assert not visible_mask(dim, NIGHT, min_snr=2.0).any()     # < 0.18: not at 2 noise std
    assert visible_mask(dim, DAY, min_snr=2.0)[inner].all()    # a cleaner sensor resolves it


def test_daylight_and_small_dark_details_stay_visible():
    img = np.full((100, 100, 3), 120, np.uint8)
    img[45:52, 45:52] = 0                                      # a black tyre-sized patch in the light
    assert visible_mask(img, NIGHT).all()
    day = np.full((50, 60, 3), 0.08, np.float32)              # float images are in [0, 1]; 0.08 = the
    assert visible_mask(day, DAY).all()                        # darkest daylight pixels measured


def test_frames_carry_their_noise_model_and_bad_input_is_refused():
    from types import SimpleNamespace
    img, _ = _night()
    assert frame_visible(SimpleNamespace(rgb=img, noise=NIGHT)).sum() < frame_visible(SimpleNamespace(rgb=img)).sum()
    assert visible_mask(img, NIGHT, min_snr=0.0).all()
    with pytest.raises(ValueError):
        visible_mask(np.zeros((10, 10)))
