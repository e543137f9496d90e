import math
from types import SimpleNamespace

import numpy as np

from chungus_bullet.envs.jackal_nav import Sensors
from chungus_bullet.nav.elevation import MapConfig
from chungus_bullet.nav.methods import Ask, Method, MethodEvent, MethodName, Predictor, VisionMethod

from .test_elevation import H, W, camera, render_depth


class _Predictor:
    """A head that calls everything 0.1 until it asks about the second frame and is retrained,
    then 0.9."""
    backbone_name = None
    can_request = False

    def __init__(self):
        self.calls = 0
        self.value = 0.1

    def on_tick(self, state):
        pass

    def request(self, req):
        pass

    def stats(self):
        return {}

    def status(self):
        return ""

    def assess(self, frame, tick, visible=None, at=None):
        self.calls += 1
        if self.calls == 2:
            return None, "ask"
        return np.full((H, W), self.value, np.float32), None

    def ask(self, pending):
        self.value = 0.9
        return np.full((H, W), self.value, np.float32), MethodEvent("000002", 2, 3.0, 0.0, 0.1)


class _Sim:
    def __init__(self):
        self.yaw = 0.0

    def camera(self):
        K, T = camera(yaw=self.yaw)
        return SimpleNamespace(rgb=np.zeros((H, W, 3), np.uint8), depth=render_depth(K, T), K=K, T_world_cam=T)


def test_after_a_retrain_the_cells_out_of_view_keep_the_old_value_until_seen_again():
    """A retrain marks the map stale: the cells in view take the new head's value outright, the
    cells seen only before (now behind the camera) keep the old one until they are seen again."""
    method = VisionMethod("chungus", _Predictor(), MapConfig((-8, -8, 8, 8), shadow_px=0), every=1)
    assert isinstance(method, Method) and isinstance(method.predictor, Predictor) and method.name is MethodName.CHUNGUS
    sim = _Sim()
    assert method.update(Sensors(0, 0.0, sim.camera()), None) is None    # looking along +x: all 0.1
    ahead = method.map.trav_seen.copy()
    sim.yaw = math.pi
    pending = method.update(Sensors(1, 0.1, sim.camera()), None)         # turned round; it asks
    assert isinstance(pending, Ask) and pending.assessment == "ask"
    event = method.answer(pending)                                      # ... and the head retrains
    assert event.n_labels == 2
    behind = method.map.trav_seen & ~ahead
    assert ahead.sum() > 100 and behind.sum() > 100
    assert np.allclose(method.map.traversability[behind], 0.9)
    assert np.allclose(method.map.traversability[ahead], 0.1)
    assert method.map.trav_stale[ahead].all()
    sim.yaw = 0.0
    method.update(Sensors(2, 0.2, sim.camera()), None)                  # seen again: the new value outright
    assert np.allclose(method.map.traversability[ahead], 0.9)
