"""Small hand-made world specs for the sim tests."""
from chungus_bullet.sim.worldspec import spec_from_dict


def field_spec(objects=(), zones=(), meshes=None, bounds=(-10, -10, 10, 10), tasks=None, base="short_grass", markings=()):
    meshes = dict(meshes or {})
    d = {
        "schema_version": 1, "name": "test", "kind": "custom", "seed": 0, "bounds": list(bounds),
        "terrain": {"base": base, "resolution": 0.1, "zones": list(zones), "markings": list(markings)},
        "meshes": meshes, "objects": list(objects), "lighting": {},
        "tasks": tasks or [{"name": "t", "start": [-8.0, 0.0, 0.0], "waypoints": [[8.0, 0.0]]}],
    }
    return spec_from_dict(d)


def wall_with_gap_spec(gap_y=5.0):
    """A wall across x = 0 from y = -10 to gap_y - 1 and from gap_y + 1 to 10 (a 2 m gap)."""
    lo = gap_y - 1.0 + 10.0
    hi = 10.0 - (gap_y + 1.0)
    meshes = {"w_lo": {"procedural": "wall", "seed": 0, "params": {"length": lo, "height": 2.0, "thickness": 0.3}},
              "w_hi": {"procedural": "wall", "seed": 0, "params": {"length": hi, "height": 2.0, "thickness": 0.3}}}
    objects = [{"class": "wall", "mesh": "w_lo", "pose": [0.0, -10 + lo / 2, 0.0, 1.5707963], "scale": 1.0},
               {"class": "wall", "mesh": "w_hi", "pose": [0.0, 10 - hi / 2, 0.0, 1.5707963], "scale": 1.0}]
    return field_spec(objects, meshes=meshes)
