"""Terrain and object classes: ground-truth traversability in [0, 1] and physical effect.

The oracle annotator and every evaluation read `traversability`; the simulator reads the
physical fields:
- `solid`: contact with the robot is a crash (objects only);
- `lidar_visible`: the 2D LiDAR's rays hit it (tall grass is passable but a "wall" to LiDAR);
- `traction`: factor on the wheel speed while the robot is on it (1 = full speed, 0 = stuck);
- `height`: typical height [m] (objects), for documentation and generators.

Class ids are stable (they appear in segmentation-derived maps): never renumber, only append.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ClassInfo:
    id: int
    name: str
    kind: str               # "terrain" | "object"
    traversability: float   # ground truth in [0, 1]
    solid: bool = False     # contact = crash
    lidar_visible: bool = False
    traction: float = 1.0   # wheel-speed factor on this ground, 0 = stuck
    height: float = 0.0     # [m] typical height of the object


_TABLE = [
    # terrain: what the robot drives on
    ClassInfo(0, "asphalt", "terrain", 1.00, traction=1.00),
    ClassInfo(1, "concrete", "terrain", 1.00, traction=1.00),
    # gravel, dirt and short grass are as good as pavement for a Jackal: within the oracle's 0.1
    # of asphalt, so it answers "equal" (an ordinal label between two good grounds would push
    # them the ranking margin apart and leave no room above tall grass and mud)
    ClassInfo(2, "gravel", "terrain", 0.90, traction=0.85),
    ClassInfo(3, "dirt", "terrain", 0.90, traction=0.95),
    ClassInfo(4, "short_grass", "terrain", 0.90, traction=0.90),
    ClassInfo(5, "tall_grass", "terrain", 0.60, lidar_visible=True, traction=0.70, height=0.8),
    ClassInfo(6, "mud", "terrain", 0.35, traction=0.45),
    ClassInfo(7, "deep_mud", "terrain", 0.00, traction=0.00),
    ClassInfo(8, "water", "terrain", 0.00, traction=0.00),
    ClassInfo(9, "spill", "terrain", 0.30, traction=0.50),
    # objects: solid obstacles (contact = crash)
    ClassInfo(20, "tree", "object", 0.0, solid=True, lidar_visible=True, height=6.0),
    ClassInfo(21, "rock", "object", 0.0, solid=True, lidar_visible=False, height=0.3),
    ClassInfo(22, "log", "object", 0.0, solid=True, lidar_visible=False, height=0.3),
    ClassInfo(23, "bush", "object", 0.0, solid=True, lidar_visible=True, height=1.0),
    ClassInfo(24, "shelf", "object", 0.0, solid=True, lidar_visible=True, height=2.5),
    ClassInfo(25, "pallet", "object", 0.0, solid=True, lidar_visible=False, height=0.15),
    ClassInfo(26, "box", "object", 0.0, solid=True, lidar_visible=True, height=0.6),
    ClassInfo(27, "car", "object", 0.0, solid=True, lidar_visible=True, height=1.5),
    ClassInfo(28, "parking_block", "object", 0.0, solid=True, lidar_visible=False, height=0.12),
    ClassInfo(29, "curb", "object", 0.0, solid=True, lidar_visible=False, height=0.15),
    ClassInfo(30, "pole", "object", 0.0, solid=True, lidar_visible=True, height=6.0),
    ClassInfo(31, "wall", "object", 0.0, solid=True, lidar_visible=True, height=4.0),
    # passable objects: visible geometry the robot drives through
    ClassInfo(40, "grass_tuft", "object", 0.60, solid=False, lidar_visible=True, height=0.8),
    # not an object of the world
    ClassInfo(60, "sky", "other", 0.0),
    ClassInfo(61, "robot", "other", 0.0),
]

CLASSES: dict[str, ClassInfo] = {c.name: c for c in _TABLE}
CLASSES_BY_ID: dict[int, ClassInfo] = {c.id: c for c in _TABLE}
TERRAIN_CLASSES = tuple(c.name for c in _TABLE if c.kind == "terrain")
OBJECT_CLASSES = tuple(c.name for c in _TABLE if c.kind == "object")
SKY_ID = CLASSES["sky"].id
ROBOT_ID = CLASSES["robot"].id
MAX_CLASS_ID = max(CLASSES_BY_ID)


def traversability_lut() -> list[float]:
    """Per-class-id traversability (index = class id), NaN-free; unused ids are 0."""
    lut = [0.0] * (MAX_CLASS_ID + 1)
    for c in _TABLE:
        lut[c.id] = c.traversability
    return lut


def traction_lut() -> list[float]:
    lut = [1.0] * (MAX_CLASS_ID + 1)
    for c in _TABLE:
        lut[c.id] = c.traction
    return lut
