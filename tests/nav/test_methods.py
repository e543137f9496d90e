import math
from types import SimpleNamespace

import numpy as np
import pytest

from chungus_bullet.errors import UserError
from chungus_bullet.nav.episode import EpisodeConfig
from chungus_bullet.nav.methods import MethodEvent, Timings, VisionMethod

from .test_elevation import H, W, camera, render_depth


class _Predictor:
    """A head that calls everything 0.1 until it is retrained (the second frame), then 0.9; its
    features are one channel of 1.0 everywhere."""
    def __init__(self):
        self.calls = 0
        self.value = 0.1
        self.last_coefficients = None

    def __call__(self, frame, tick, visible=None):
        self.calls += 1
        event = None
        if self.calls == 2:
            self.value = 0.9
            event = MethodEvent("000002", 2, 3.0, 0.0, 0.1)
        self.last_coefficients = np.ones((1, 12, 16), np.float32)
        return np.full((H, W), self.value, np.float32), event

    def enable_coefficients(self):
        return 1

    def navigate_coefficients(self, coef):
        return np.full(len(coef), self.value, np.float32)


class _Sim:
    def __init__(self):
        self.yaw = 0.0

    def camera(self):
        K, T = camera(yaw=self.yaw)
        return SimpleNamespace(rgb=np.zeros((H, W, 3), np.uint8), depth=render_depth(K, T), K=K, T_world_cam=T)


@pytest.mark.parametrize("repredict", [False, True])
def test_repredict_gives_cells_out_of_view_the_retrained_heads_value(repredict):
    """After a retrain, with repredict the cells seen only before (now behind the camera) take the
    new head's value; without it they keep the old head's until they are seen again."""
    method = VisionMethod("chungus", _Predictor(), (-8, -8, 8, 8), every=1, repredict=repredict, shadow_px=0)
    sim = _Sim()
    method.update(sim, None, 0, Timings())                         # looking along +x: all 0.1
    ahead = method.map.trav_seen.copy()
    sim.yaw = math.pi
    method.update(sim, None, 1, Timings())                         # turned round; the head retrains
    behind = method.map.trav_seen & ~ahead
    assert ahead.sum() > 100 and behind.sum() > 100
    assert np.allclose(method.map.traversability[behind], 0.9)
    assert np.allclose(method.map.traversability[ahead], 0.9 if repredict else 0.1)


def test_repredict_needs_a_head_that_retrains_and_factored_features():
    with pytest.raises(UserError, match="repredict-map"):
        EpisodeConfig(method="big-chungus", repredict_map=True)
    with pytest.raises(UserError, match="factored"):
        VisionMethod("chungus", lambda frame, tick, visible=None: (None, None), (-8, -8, 8, 8), repredict=True)
