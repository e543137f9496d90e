"""What differs between the navigation methods: only how the BEV traversability map is made.

    blind        every cell traversable (1.0)
    lidar        occupancy grid from the 2D LiDAR (occupied = 0, free = 1, inflated by the radius)
    chungus      elevation map + traversability layer fused from the HiL-trained head's prediction
    big-chungus  the same, from a head trained offline (a checkpoint)
    wvn          the same, from Wild Visual Navigation's head trained online from proprioception
    wvn-5min     WVN after 5 min of simulated teleoperation in the world (wvn/)

Every method is a `Method` (the Protocol below): it declares the `sensors` it reads and how often
(JackalNavEnv renders them), takes each tick's `Sensors` (arrays: a CameraFrame, a LidarScan, or
nothing) and the robot's state in `update`, and gives `bev() -> (trav, origin, resolution)`, the
map the one shared controller reads, and `traction()`, the same grid before the footprint growth
(the model's mu). A method whose predictor learns from a person (CHUNGUS) may return an `Ask` from
`update`: the episode stops the robot, then calls `answer(ask) -> MethodEvent`, which asks,
retrains and fuses the frame (docs/ARCHITECTURE.md, "Asks"); the Ask is the ask's whole state.
The vision methods' map is the elevation map's traversability layer min-filtered by the robot's
radius (the controller treats the robot as a point); the LiDAR grid is already inflated by it.
Stage times go to the active `timing.Timings`. Nothing here knows about the controller or the
episode's bookkeeping.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from enum import Enum
from typing import Protocol, runtime_checkable

import numpy as np

from .. import timing
from ..errors import UserError
from ..perception.visibility import frame_visible
from .elevation import ElevationMap, MapConfig, erode_traversability
from .occupancy import OccupancyConfig, OccupancyGrid


class MethodName(str, Enum):
    """The config's `method` values."""
    BLIND = "blind"
    LIDAR = "lidar"
    CHUNGUS = "chungus"
    BIG_CHUNGUS = "big-chungus"
    WVN = "wvn"
    WVN_5MIN = "wvn-5min"
    GT_VISION = "gt-vision"      # the camera's ground-truth traversability fused like a prediction:
                                 # an upper bound for the mapping + controller (for diagnosis)

    @property
    def learns_from_a_person(self) -> bool:
        return self is MethodName.CHUNGUS

    @property
    def wvn(self) -> bool:
        return self in (MethodName.WVN, MethodName.WVN_5MIN)


METHODS = tuple(m.value for m in MethodName)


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
class Ask:
    """A frame a method wants to ask about before it fuses it: the predictor's assessment, the
    frame and its visibility mask, and the perception time spent on it so far."""
    assessment: object
    frame: object
    visible: np.ndarray | None
    perception_s: float


@runtime_checkable
class Predictor(Protocol):
    """What feeds a camera map its per-pixel traversability (run/predictors.py, wvn/online.py)."""
    backbone_name: str | None
    can_request: bool           # it takes a trigger's AskRequest now (`request`)

    def on_tick(self, state) -> None:
        """Every control tick, with the robot's state (WVN learns from proprioception)."""

    def assess(self, frame, tick: int, visible=None, at=None):
        """(traversability (H, W) or a deferred one, None), or (None, assessment) to ask first.
        `at`: (drive time, x, y, yaw) of the tick."""

    def ask(self, assessment):
        """(traversability, MethodEvent or None) after asking about an assessed frame."""

    def request(self, req) -> None:
        """A trigger's AskRequest (hil/asks.py), asked about in a coming frame."""

    def stats(self) -> dict:
        """What result.json's method_stats holds."""

    def status(self) -> str:
        """The status line's words about what it learned ("labels 3 (2 img)")."""


@runtime_checkable
class Method(Protocol):
    name: MethodName
    sensors: dict               # {"camera" | "lidar": every n ticks}
    backbone_name: str | None   # the feature backbone (None: no camera)
    prediction: object          # the last fused per-pixel traversability (None: none yet)
    can_request: bool           # a trigger may hand it an AskRequest now

    def update(self, sensors, state) -> Ask | None: ...
    def answer(self, ask: Ask) -> MethodEvent | None: ...
    def request(self, req) -> None: ...
    def bev(self): ...
    def traction(self) -> np.ndarray: ...
    def known(self) -> np.ndarray: ...
    def stats(self) -> dict: ...
    def status(self) -> str: ...


class _MapMethod:
    """What the methods without a learner share: nothing to ask, nothing to request."""
    backbone_name = None
    prediction = None
    can_request = False

    def answer(self, ask):
        raise RuntimeError(f"{self.name.value} never asks")

    def request(self, req) -> None:
        pass

    def stats(self) -> dict:
        return {}

    def status(self) -> str:
        return ""


class BlindMethod(_MapMethod):
    name = MethodName.BLIND
    sensors: dict = {}

    def __init__(self, map_config: MapConfig):
        self.map = ElevationMap(replace(map_config, trav_prior=1.0))
        self._trav = np.ones(self.map.shape, np.float32)

    def update(self, sensors, state):
        return None

    def bev(self):
        return self._trav, self.map.origin, self.map.resolution

    def traction(self) -> np.ndarray:
        return self._trav

    def known(self) -> np.ndarray:
        return np.ones(self.map.shape, bool)


class LidarMethod(_MapMethod):
    name = MethodName.LIDAR

    def __init__(self, map_config: MapConfig, every: int = 1, max_range: float = 12.0):
        c = map_config
        self.grid = OccupancyGrid(OccupancyConfig(bounds=tuple(c.bounds), resolution=c.resolution, margin=c.margin,
                                                  inflation_radius=c.robot_radius, max_range=max_range))
        self.every = max(1, int(every))
        self.sensors = {"lidar": self.every}
        self._trav = self.grid.traversability_map()
        self._raw = self._trav

    def update(self, sensors, state):
        scan = sensors.lidar if sensors.tick % self.every == 0 else None
        if scan is None:
            return None
        with timing.stage("mapping"):
            T = np.asarray(scan.T_world_lidar)
            self.grid.update(scan, (T[0, 3], T[1, 3], math.atan2(T[1, 0], T[0, 0])))
            self._trav = self.grid.traversability_map()
            self._raw = self.grid.traversability_map(inflate=False)
        return None

    def bev(self):
        return self._trav, self.grid.origin, self.grid.resolution

    def traction(self) -> np.ndarray:
        return self._raw

    def known(self) -> np.ndarray:
        return self.grid.seen


class FixedPredictor:
    """A predictor that never asks: `fn(frame) -> (H, W) traversability`."""
    backbone_name = None
    can_request = False

    def __init__(self, fn):
        self.fn = fn

    def on_tick(self, state) -> None:
        pass

    def assess(self, frame, tick, visible=None, at=None):
        return self.fn(frame), None

    def ask(self, assessment):
        raise RuntimeError(f"{type(self).__name__} never asks")

    def request(self, req) -> None:
        pass

    def stats(self) -> dict:
        return {}

    def status(self) -> str:
        return ""


class VisionMethod:
    """Camera -> per-pixel traversability (the Predictor) -> elevation map layer. `visible` is the
    frame's visibility mask (perception/visibility.py) or None when every pixel counts."""

    def __init__(self, name, predictor: Predictor, map_config: MapConfig, every: int = 3, min_snr: float = 0.0):
        self.name = MethodName(name)
        self.min_snr = float(min_snr)     # pixels the camera cannot resolve from its noise: not fused
        self.predictor = predictor
        self.map = ElevationMap(map_config)
        self.every = max(1, int(every))
        self.sensors = {"camera": self.every}
        self.robot_radius = map_config.robot_radius
        self.refresh_on_retrain = map_config.refresh_on_retrain
        self._raw = self.map.traversability_map()
        self._trav = erode_traversability(self._raw, self.robot_radius, self.map.resolution)
        self.prediction = None

    @property
    def backbone_name(self) -> str | None:
        return self.predictor.backbone_name

    @property
    def can_request(self) -> bool:
        return self.predictor.can_request

    def request(self, req) -> None:
        self.predictor.request(req)

    def stats(self) -> dict:
        return self.predictor.stats()

    def status(self) -> str:
        return self.predictor.status()

    def update(self, sensors, state):
        t0 = time.perf_counter()          # a predictor that learns from the drive itself (WVN):
        self.predictor.on_tick(state)     # its time is perception time, not a perception call
        timing.add("perception", time.perf_counter() - t0, calls=0)
        frame = sensors.camera if sensors.tick % self.every == 0 else None
        if frame is None:
            return None
        t1 = time.perf_counter()
        # pixels that show nothing (night, outside every light) say nothing about the ground:
        # not fused (their cells keep what they had) and not asked about (perception/visibility.py)
        seen = frame_visible(frame, self.min_snr) if self.min_snr > 0 else None
        at = (float(sensors.t), *(float(v) for v in state.pose)) if state is not None else None
        trav, pending = self.predictor.assess(frame, sensors.tick, seen, at)
        assess_s = time.perf_counter() - t1
        if pending is not None:           # the episode stops the robot, then calls answer()
            return Ask(pending, frame, seen, assess_s)
        self._fuse(frame, seen, trav, assess_s)
        return None

    def answer(self, ask: Ask) -> MethodEvent | None:
        """Ask about the frame `update` held back (the robot stands still), then fuse it; None
        when nothing could be asked after all (no pixel to label)."""
        t0 = time.perf_counter()
        trav, event = self.predictor.ask(ask.assessment)
        # a labelling pause is not perception time: take it out of the stage
        pause = (event.annotation_wall_s + event.retrain_s) if event is not None else 0.0
        perception_s = ask.perception_s + max(0.0, time.perf_counter() - t0 - pause)
        if event is not None and event.n_labels and self.refresh_on_retrain:
            self.map.mark_stale()   # the head was retrained: what the old one said is replaced
        self._fuse(ask.frame, ask.visible, trav, perception_s)
        return event

    def _fuse(self, frame, seen, trav, perception_s: float) -> None:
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
        timing.add("perception", perception_s + at_s)
        timing.add("mapping", time.perf_counter() - t0 - at_s)
        self.prediction = trav

    def bev(self):
        return self._trav, self.map.origin, self.map.resolution

    def traction(self) -> np.ndarray:
        return self._raw

    def known(self) -> np.ndarray:
        return self.map.trav_seen
