"""WVN's self-supervised label from proprioception (docs/ARCHITECTURE.md, "WVN"): how well the
robot tracks its commanded speed.

    gen = SupervisionGenerator(WvnConfig())
    label = gen.update(v_cmd, v)      # at 10 Hz: commanded and achieved forward speed [m/s]

error e = ((v_cmd - v) / max(|v_cmd|, speed_floor))^2 (`wvn.speed_norm = "commanded"`, ours; WVN's
"fixed": the mean over vx, vy of the squared error over 1 m/s, with vy = 0 for the simulator's
skid-steer twist (v, w)) -> 1-D Kalman filter with a Huber weight -> label = clamp(sigmoid(-slope (x - cutoff)),
0.001, 1). Steady state: free driving reads 0.99, tall grass (70% of the speed) 0.96, mud (45%) 0.26, half
the commanded speed 0.5, a stall 0.001.
"""
from __future__ import annotations

import math

from .config import WvnConfig


class KalmanFilter1D:
    """Identity models; a Huber weight on the innovation (WVN's utils/kalman_filter.py)."""

    def __init__(self, q: float, r: float, p0: float, x0: float = 0.0, huber: float = 0.5):
        self.q, self.r, self.p, self.x, self.huber = float(q), float(r), float(p0), float(x0), float(huber)

    def update(self, z: float) -> float:
        self.p += self.q
        nu = float(z) - self.x
        a = abs(nu) / math.sqrt(self.r)
        w = 1.0 if a <= self.huber else self.huber / a
        k = w * self.p / (self.p + self.r)
        self.x += k * nu
        self.p = (1.0 - k) * self.p
        return self.x


def tracking_error(v_cmd: float, v: float, speed_norm: str = "commanded", speed_floor: float = 0.2) -> float:
    """The squared speed error: relative to the commanded speed (ours), or WVN's mean over
    (vx, vy) of the squared error over 1 m/s (vy is 0 here: a skid-steer robot)."""
    dv = float(v_cmd) - float(v)
    if speed_norm == "fixed":
        return dv * dv / 2.0
    return (dv / max(abs(float(v_cmd)), speed_floor)) ** 2


def label_from_error(x: float, slope: float, cutoff: float) -> float:
    z = -slope * (x - cutoff)
    s = 1.0 / (1.0 + math.exp(-z)) if z > -60 else 0.0
    return min(max(s, 0.001), 1.0)


class SupervisionGenerator:
    def __init__(self, config: WvnConfig = WvnConfig()):
        c = self.config = config
        self.kf = KalmanFilter1D(c.kf_process_noise, c.kf_measurement_noise, c.kf_initial_cov)
        self.label = 1.0

    def update(self, v_cmd: float, v: float) -> float:
        c = self.config
        x = self.kf.update(tracking_error(v_cmd, v, c.speed_norm, c.speed_floor))
        self.label = label_from_error(x, c.sigmoid_slope, c.sigmoid_cutoff)
        return self.label
