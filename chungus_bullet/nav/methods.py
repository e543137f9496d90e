"""What differs between the navigation methods: only how the BEV traversability map is made.

    blind        every cell traversable (1.0)
    lidar        occupancy grid from the 2D LiDAR (occupied = 0, free = 1, inflated by the radius)
    chungus      elevation map + traversability layer fused from the HiL-trained head's prediction
    big-chungus  the same, from a head trained offline (a checkpoint)
    wvn          the same, from Wild Visual Navigation's head trained online from proprioception
    wvn-5min     WVN after 5 min of simulated teleoperation in the world (wvn/)

Every method exposes `update(sim, state, tick, timings) -> pending ask | None` (called once per
control tick; sensors run at their own rate), `bev() -> (trav, origin, resolution)`, the map the
one shared controller reads, and `traction()`, the same grid before the footprint growth (the
model's mu). A method whose predictor learns from a person (CHUNGUS) may return a pending ask
from `update`: the runner stops the robot, then calls `answer(pending, timings) -> MethodEvent`,
which asks, retrains and fuses the frame (docs/ARCHITECTURE.md, "Asks"). The vision methods' map is the elevation map's traversability layer
min-filtered by the robot's radius (the controller treats the robot as a point); the LiDAR grid is
already inflated by it. Nothing here knows about the controller or the episode's bookkeeping.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import UserError
from ..perception.visibility import frame_visible
from .elevation import ElevationMap, MapConfig, erode_traversability
from .occupancy import OccupancyConfig, OccupancyGrid

METHODS = ("blind", "lidar", "chungus", "big-chungus", "wvn", "wvn-5min", "gt-vision")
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
    reason: str = "novel"      # hil.asks.Reason's value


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

    def __init__(self, map_config: MapConfig):
        self.map = ElevationMap(replace(map_config, trav_prior=1.0))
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

    def __init__(self, map_config: MapConfig, every: int = 1, max_range: float = 12.0):
        c = map_config
        self.grid = OccupancyGrid(OccupancyConfig(bounds=tuple(c.bounds), resolution=c.resolution, margin=c.margin,
                                                  inflation_radius=c.robot_radius, max_range=max_range))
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


class FixedPredictor:
    """A predictor that never asks: `fn(frame) -> (H, W) traversability`."""

    def __init__(self, fn):
        self.fn = fn

    def assess(self, frame, tick, visible=None):
        return self.fn(frame), None


class VisionMethod:
    """Camera -> per-pixel traversability -> elevation map layer. `predictor.assess(frame, tick,
    visible)` returns (traversability (H, W), None), or (None, pending) when it wants to ask about
    the frame first; `predictor.ask(pending)` then returns (traversability, MethodEvent).
    `visible` is the frame's visibility mask (perception/visibility.py) or None when every pixel
    counts."""

    def __init__(self, name: str, predictor, map_config: MapConfig, every: int = 3, min_snr: float = 0.0):
        self.name = name
        self.min_snr = float(min_snr)     # pixels the camera cannot resolve from its noise: not fused
        self.predictor = predictor
        self.map = ElevationMap(map_config)
        self.every = max(1, int(every))
        self.robot_radius = map_config.robot_radius
        self.refresh_on_retrain = map_config.refresh_on_retrain
        self._raw = self.map.traversability_map()
        self._trav = erode_traversability(self._raw, self.robot_radius, self.map.resolution)
        self._held = None                 # (frame, visible, render s, perception s) of a pending ask
        self.last_frame = None
        self.last_prediction = None

    def update(self, sim, state, tick, timings: Timings):
        hook = getattr(self.predictor, "on_tick", None)
        if hook is not None:              # a predictor that learns from the drive itself (WVN):
            t0 = time.perf_counter()      # its time is perception time, not a perception call
            hook(state)
            timings.perception += time.perf_counter() - t0
        if tick % self.every:
            return None
        t0 = time.perf_counter()
        frame = sim.camera()
        t1 = time.perf_counter()
        # pixels that show nothing (night, outside every light) say nothing about the ground:
        # not fused (their cells keep what they had) and not asked about (perception/visibility.py)
        seen = frame_visible(frame, self.min_snr) if self.min_snr > 0 else None
        trav, pending = self.predictor.assess(frame, tick, seen)
        t2 = time.perf_counter()
        timings.add("render", t1 - t0)
        if pending is not None:           # the runner stops the robot, then calls answer()
            self._held = (frame, seen, t2 - t1)
            return pending
        self._fuse(frame, seen, trav, None, timings, t2 - t1)
        return None

    def answer(self, pending, timings: Timings) -> MethodEvent | None:
        """Ask about the frame `update` held back (the robot stands still), then fuse it; None
        when nothing could be asked after all (no pixel to label)."""
        frame, seen, assess_s = self._held
        self._held = None
        t0 = time.perf_counter()
        trav, event = self.predictor.ask(pending)
        # a labelling pause is not perception time: take it out of the stage
        pause = (event.annotation_wall_s + event.retrain_s) if event is not None else 0.0
        perception_s = assess_s + max(0.0, time.perf_counter() - t0 - pause)
        if event is not None and event.n_labels and self.refresh_on_retrain:
            self.map.mark_stale()   # the head was retrained: what the old one said is replaced
        self._fuse(frame, seen, trav, event, timings, perception_s)
        return event

    def _fuse(self, frame, seen, trav, event, timings: Timings, perception_s: float) -> None:
        """Fuse the frame's prediction; a deferred one is evaluated here, at the map's pixels, and
        that time is perception's (with the `perception_s` of the predictor's call)."""
        t0 = time.perf_counter()
        at_s = 0.0
        self.map.update_depth(frame.depth, frame.K, frame.T_world_cam)
        if hasattr(trav, "at"):           # a deferred prediction: evaluated only where the map reads
            if tuple(trav.shape) != tuple(np.shape(frame.depth)):     # (perception/pointwise.py)
                raise UserError(f"traversability image {tuple(trav.shape)} and depth {np.shape(frame.depth)} differ in shape")
            reads = self.map.trav_reads(frame.depth, frame.K, frame.T_world_cam)
            t_at = time.perf_counter()
            vals = trav.at(reads.pixels)
            at_s = time.perf_counter() - t_at
            if seen is not None and not seen.all():
                vals = np.where(np.asarray(seen).reshape(-1)[reads.pixels], vals, np.float32(np.nan))
            self.map.fuse_reads(reads, vals)
        else:
            fuse = trav
            if seen is not None and not seen.all():
                fuse = np.where(seen, np.asarray(trav, np.float32), np.float32(np.nan))
            self.map.fuse_traversability(fuse, frame.depth, frame.K, frame.T_world_cam)
        self._raw = self.map.traversability_map()
        self._trav = erode_traversability(self._raw, self.robot_radius, self.map.resolution)
        timings.add("perception", perception_s + at_s)
        timings.add("mapping", time.perf_counter() - t0 - at_s)
        self.last_frame = frame
        self.last_prediction = trav

    def bev(self):
        return self._trav, self.map.origin, self.map.resolution

    def traction(self) -> np.ndarray:
        return self._raw

    def known(self) -> np.ndarray:
        return self.map.trav_seen
