"""Small hand-written worlds for the navigation tests (no generator needed)."""
from __future__ import annotations

from chungus_bullet.sim.worldspec import spec_from_dict


def corridor_world(length: float = 10.0) -> dict:
    """A 10 m route on asphalt: a low parking block (under the LiDAR plane) straight ahead, a
    tall box further on, a deep-mud patch beside the line. Straight driving hits the block."""
    return {
        "schema_version": 1, "name": "test_corridor", "kind": "custom", "seed": 0,
        "bounds": [-3.0, -5.0, length + 3.0, 5.0],
        "terrain": {"base": "asphalt", "resolution": 0.1,
                    "zones": [{"class": "deep_mud", "shape": "rect", "center": [6.5, -2.2], "size": [2.0, 2.0]}]},
        "meshes": {"block": {"procedural": "cuboid", "params": {"size": [0.4, 2.4, 0.15], "material": "concrete"}},
                   "box": {"procedural": "cuboid", "params": {"size": [0.6, 0.6, 0.8]}}},
        "objects": [
            {"class": "parking_block", "mesh": "block", "pose": [4.0, 0.0, 0.0, 0.0]},
            {"class": "box", "mesh": "box", "pose": [7.5, 1.2, 0.0, 0.0]},
        ],
        "lighting": {"ambient": 0.6, "diffuse": 0.6, "specular": 0.1, "sun_direction": [0.3, 0.2, 1.0],
                     "sky_color": [0.6, 0.7, 0.9], "night": False},
        "tasks": [{"name": "corridor", "start": [0.0, 0.0, 0.0], "waypoints": [[length, 0.0]],
                   "reach_tolerance": 0.8}],
    }


def corridor_spec(length: float = 10.0):
    return spec_from_dict(corridor_world(length), base_dir=".", source="test_corridor")
