"""What differs between the navigation methods: only how the BEV traversability map is made.

    blind        every cell traversable (1.0)
    lidar        occupancy grid from the 2D LiDAR (occupied = 0, free = 1, inflated by the radius)
    chungus      elevation map + traversability layer fused from the HiL-trained head's prediction
    big-chungus  the same, from a head trained offline (a checkpoint)

Every method exposes `update(sim, state, tick, timings) -> MethodEvent | None` (called once per
control tick; sensors run at their own rate), `bev() -> (trav, origin, resolution)`, the map the
one shared controller reads, and `traction()`, the same grid before the footprint growth (the
model's mu). The vision methods' map is the elevation map's traversability layer
min-filtered by the robot's radius (the controller treats the robot as a point); the LiDAR grid is
already inflated by it. Nothing here knows about the controller or the episode's bookkeeping.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import UserError
from ..perception.visibility import blurred_luminance, frame_visible, light_confidence
from .elevation import ElevationMap, MapConfig, erode_traversability
from .occupancy import OccupancyConfig, OccupancyGrid

METHODS = ("blind", "lidar", "chungus", "big-chungus", "gt-vision")
# gt-vision: the camera's ground-truth traversability image fused like a prediction - an upper
# bound for the mapping + controller (not a method of the paper; for diagnosis)


@dataclass
class MethodEvent:
    """A HiL pause on this tick (the robot was stopped while a label was asked)."""
    frame_id: str
    n_labels: int
    annotation_s: float        # charged to the episode clock
    annotation_wall_s: float
    retrain_s: float
    quit: bool = False
    reason: str = "novel"      # novel | blocked


@dataclass
class Timings:
    """Wall seconds per stage, summed over the episode (divide by ticks for per-tick)."""
    render: float = 0.0
    perception: float = 0.0
    mapping: float = 0.0
    control: float = 0.0
    physics: float = 0.0
    calls: dict = field(default_factory=lambda: {"render": 0, "perception": 0, "mapping": 0,
                                                 "control": 0, "physics": 0})

    def add(self, stage: str, seconds: float) -> None:
        setattr(self, stage, getattr(self, stage) + seconds)
        self.calls[stage] += 1

    def total(self) -> float:
        return self.render + self.perception + self.mapping + self.control + self.physics


class BlindMethod:
    name = "blind"

    def __init__(self, bounds, resolution: float = 0.1, margin: float = 2.0):
        self.map = ElevationMap(MapConfig(bounds=tuple(bounds), resolution=resolution, margin=margin,
                                          trav_prior=1.0))
        self._trav = np.ones(self.map.shape, np.float32)
        self.last_frame = None
        self.last_prediction = None

    def update(self, sim, state, tick, timings: Timings):
        return None

    def bev(self):
        return self._trav, self.map.origin, self.map.resolution

    def traction(self) -> np.ndarray:
        return self._trav

    def known(self) -> np.ndarray:
        return np.ones(self.map.shape, bool)


class LidarMethod:
    name = "lidar"

    def __init__(self, bounds, resolution: float = 0.1, robot_radius: float = 0.3, every: int = 1,
                 max_range: float = 12.0, margin: float = 2.0):
        self.grid = OccupancyGrid(OccupancyConfig(bounds=tuple(bounds), resolution=resolution, margin=margin,
                                                  inflation_radius=robot_radius, max_range=max_range))
        self.every = max(1, int(every))
        self._trav = self.grid.traversability_map()
        self._raw = self._trav
        self.last_frame = None
        self.last_prediction = None

    def update(self, sim, state, tick, timings: Timings):
        if tick % self.every:
            return None
        t0 = time.perf_counter()
        scan = sim.lidar()
        t1 = time.perf_counter()
        T = np.asarray(scan.T_world_lidar)
        pose = (T[0, 3], T[1, 3], math.atan2(T[1, 0], T[0, 0]))
        self.grid.update(scan, pose)
        self._trav = self.grid.traversability_map()
        self._raw = self.grid.traversability_map(inflate=False)
        t2 = time.perf_counter()
        timings.add("render", t1 - t0)
        timings.add("mapping", t2 - t1)
        return None

    def bev(self):
        return self._trav, self.grid.origin, self.grid.resolution

    def traction(self) -> np.ndarray:
        return self._raw

    def known(self) -> np.ndarray:
        return self.grid.seen


class VisionMethod:
    """Camera -> per-pixel traversability -> elevation map layer. `predictor(frame, frame_id,
    visible)` returns (traversability (H, W), MethodEvent | None); `visible` is the frame's
    visibility mask (perception/visibility.py) or None when every pixel counts."""

    def __init__(self, name: str, predictor, bounds, resolution: float = 0.1, robot_radius: float = 0.3,
                 every: int = 3, trav_prior: float = 0.5, margin: float = 2.0, step_check: bool = False,
                 refresh_on_retrain: bool = True, project_at_top: bool = True, min_snr: float = 0.0,
                 light_weighting: bool = False, shadow_px: int = MapConfig.shadow_px,
                 repredict: bool = False):
        self.name = name
        self.min_snr = float(min_snr)     # pixels the camera cannot resolve from its noise: not fused
        self.predictor = predictor
        # repredict: after a retrain every cell seen so far takes the new head's value of its fused
        # features (the predictor must give them: `enable_coefficients`, `last_coefficients`,
        # `navigate_coefficients`), not only the cells in view
        enable = getattr(predictor, "enable_coefficients", None)
        dim = int(enable()) if repredict and enable is not None else 0
        if repredict and not dim:
            raise UserError("--repredict-map needs CHUNGUS with a factored backbone (embedded, embedded-geo)")
        self.repredict = dim > 0
        self.map = ElevationMap(MapConfig(bounds=tuple(bounds), resolution=resolution, margin=margin,
                                          trav_prior=trav_prior, step_check=step_check,
                                          project_at_top=project_at_top,
                                          trav_light_weighting=light_weighting, shadow_px=shadow_px,
                                          feature_dim=dim))
        self.every = max(1, int(every))
        self.robot_radius = robot_radius
        self.refresh_on_retrain = refresh_on_retrain
        self._raw = self.map.traversability_map()
        self._trav = erode_traversability(self._raw, robot_radius, resolution)
        self.last_frame = None
        self.last_prediction = None

    def update(self, sim, state, tick, timings: Timings):
        if tick % self.every and not getattr(self.predictor, "needs_frame", False):
            return None             # (the predictor may ask for a frame now: HilPredictor.needs_frame)
        t0 = time.perf_counter()
        frame = sim.camera()
        t1 = time.perf_counter()
        # pixels that show nothing (night, outside every light) say nothing about the ground:
        # not fused (their cells keep what they had) and not asked about (perception/visibility.py)
        light = self.map.config.trav_light_weighting
        lum = blurred_luminance(frame.rgb) if light and self.min_snr > 0 else None   # one blur for both
        seen = frame_visible(frame, self.min_snr, lum=lum) if self.min_snr > 0 else None
        trav, event = self.predictor(frame, tick, seen)
        t2 = time.perf_counter()
        if event is not None and event.n_labels and self.repredict:
            self.map.repredict(self.predictor.navigate_coefficients)   # every cell: the new head's value
        elif event is not None and event.n_labels and self.refresh_on_retrain:
            self.map.mark_stale()   # the head was retrained: what the old one said is replaced
        self.map.update_depth(frame.depth, frame.K, frame.T_world_cam)
        fuse = trav
        if seen is not None and not seen.all():
            fuse = np.where(seen, np.asarray(trav, np.float32), np.float32(np.nan))
        conf = light_confidence(frame.rgb, getattr(frame, "noise", (0.0, 0.0)), lum=lum) if light else None
        coef = self.predictor.last_coefficients if self.repredict else None
        self.map.fuse_traversability(fuse, frame.depth, frame.K, frame.T_world_cam, confidence=conf,
                                     coefficients=coef)
        self._raw = self.map.traversability_map()
        self._trav = erode_traversability(self._raw, self.robot_radius, self.map.resolution)
        t3 = time.perf_counter()
        timings.add("render", t1 - t0)
        # a labelling pause is not perception time: take it out of the stage
        pause_wall = (event.annotation_wall_s + event.retrain_s) if event is not None else 0.0
        timings.add("perception", max(0.0, (t2 - t1) - pause_wall))
        timings.add("mapping", t3 - t2)
        self.last_frame = frame
        self.last_prediction = trav
        return event

    def bev(self):
        return self._trav, self.map.origin, self.map.resolution

    def traction(self) -> np.ndarray:
        return self._raw

    def known(self) -> np.ndarray:
        return self.map.trav_seen
