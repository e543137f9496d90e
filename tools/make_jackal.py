"""Generate the Clearpath Jackal model: trimesh meshes + URDF under assets/jackal/.

    .venv/bin/python tools/make_jackal.py [--out assets/jackal]

Built from the Jackal's published numbers (paper Sec. III-D): overall 0.508 x 0.430 x
0.250 m, ~17 kg, wheel radius 0.098 m, wheelbase 0.262 m, track ~0.37 m. The link frame
`base_link` sits on the wheel axles' plane (0.098 m above the ground when resting), x forward,
y left, z up. Sensors (the D435 and the 2D LiDAR) are visual-only fixed links: their mount
poses are defined once here (MOUNTS) and read back by chungus_bullet/sim/sensors.py from the
URDF, so the picture and the sensor maths cannot disagree.

The chassis' centre of mass is put at the link origin (pybullet reports a base's pose at its
centre of mass; this keeps that pose = the base_link frame, and a low mass centre is close to the
real robot's battery-in-the-floor layout). Collision geometry is primitive (a box for the chassis, spheres for the wheels: a point
contact per wheel keeps skid-steer turning smooth in Bullet); the meshes are for rendering.
The output is deterministic (no randomness), so re-running it leaves the committed files as
they are.
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import trimesh

# ----------------------------------------------------------------------------- published numbers
LENGTH = 0.508          # [m] overall length (bumpers)
WIDTH = 0.430           # [m] overall width (over the wheels)
HEIGHT = 0.250          # [m] overall height above the ground (top plate)
MASS = 17.0             # [kg]
WHEEL_RADIUS = 0.098    # [m]
WHEEL_WIDTH = 0.050     # [m]
WHEELBASE = 0.262       # [m] front-rear axle distance
TRACK = 0.370           # [m] left-right wheel centre distance

WHEEL_MASS = 0.8        # [kg] each
CHASSIS_MASS = MASS - 4 * WHEEL_MASS
BODY_WIDTH = TRACK - WHEEL_WIDTH - 0.02          # [m] chassis between the wheels
BODY_BOTTOM = -0.035                              # [m] in base_link (ground clearance 0.063 m)
BODY_TOP = HEIGHT - WHEEL_RADIUS                  # [m] in base_link (0.152)

# Sensor mounts in base_link: xyz [m], rpy [rad]. The D435 sits on the front of the top plate,
# lens ~0.30 m above the ground, pitched down 12 deg; the LiDAR on a mast, scan plane 0.40 m up.
MOUNTS = {
    "camera_link": {"xyz": (0.215, 0.0, 0.300 - WHEEL_RADIUS), "rpy": (0.0, math.radians(12.0), 0.0)},
    "lidar_link": {"xyz": (0.020, 0.0, 0.400 - WHEEL_RADIUS), "rpy": (0.0, 0.0, 0.0)},
}

COLORS = {
    "body": (0.10, 0.10, 0.11, 1.0),
    "accent": (0.95, 0.75, 0.05, 1.0),
    "tyre": (0.05, 0.05, 0.05, 1.0),
    "hub": (0.55, 0.55, 0.55, 1.0),
    "sensor": (0.20, 0.20, 0.22, 1.0),
    "lens": (0.02, 0.02, 0.05, 1.0),
}


# ----------------------------------------------------------------------------- meshes

def chamfered_box(size, chamfer: float) -> trimesh.Trimesh:
    """Box with its vertical and top edges cut: the convex hull of three inset boxes."""
    sx, sy, sz = (s / 2 for s in size)
    c = chamfer
    pts = []
    for dx, dy, dz in ((sx - c, sy, sz - c), (sx, sy - c, sz - c), (sx - c, sy - c, sz)):
        for ix in (-1, 1):
            for iy in (-1, 1):
                for iz in (-1, 1):
                    pts.append((ix * dx, iy * dy, iz * dz))
    return trimesh.convex.convex_hull(np.array(pts))


def chassis_meshes() -> dict[str, trimesh.Trimesh]:
    h = BODY_TOP - BODY_BOTTOM
    zc = (BODY_TOP + BODY_BOTTOM) / 2
    body = chamfered_box((LENGTH - 0.05, BODY_WIDTH, h - 0.01), 0.025)
    body.apply_translation((0, 0, zc - 0.005))
    # bumpers: front and rear, full body width, low
    parts = [body]
    for sgn in (-1, 1):
        b = chamfered_box((0.03, BODY_WIDTH - 0.02, 0.07), 0.01)
        b.apply_translation((sgn * (LENGTH / 2 - 0.015), 0, BODY_BOTTOM + 0.06))
        parts.append(b)
    # top plate (the mounting deck)
    plate = trimesh.creation.box((LENGTH - 0.12, BODY_WIDTH - 0.03, 0.008))
    plate.apply_translation((0, 0, BODY_TOP - 0.004))
    parts.append(plate)
    dark = trimesh.util.concatenate(parts)
    # yellow side stripes and a yellow top panel edge
    accent = []
    for sgn in (-1, 1):
        s = trimesh.creation.box((LENGTH - 0.14, 0.004, 0.035))
        s.apply_translation((0, sgn * (BODY_WIDTH / 2 + 0.001), zc + 0.02))
        accent.append(s)
    for sgn in (-1, 1):
        s = trimesh.creation.box((0.012, BODY_WIDTH - 0.06, 0.004))
        s.apply_translation((sgn * (LENGTH / 2 - 0.07), 0, BODY_TOP + 0.002))
        accent.append(s)
    return {"chassis": dark, "chassis_accent": trimesh.util.concatenate(accent)}


def wheel_meshes() -> dict[str, trimesh.Trimesh]:
    """Wheel along the link's y axis: a treaded tyre and a hub."""
    sections = 48
    tyre = trimesh.creation.cylinder(radius=WHEEL_RADIUS - 0.006, height=WHEEL_WIDTH, sections=sections)
    lugs = []
    n_lugs = 18
    for k in range(n_lugs):
        a = 2 * math.pi * k / n_lugs
        lug = trimesh.creation.box((0.018, 0.016, WHEEL_WIDTH * 0.95))
        lug.apply_translation((WHEEL_RADIUS - 0.008, 0, 0))
        lug.apply_transform(trimesh.transformations.rotation_matrix(a, (0, 0, 1)))
        lugs.append(lug)
    tyre = trimesh.util.concatenate([tyre, *lugs])
    hub = trimesh.creation.cylinder(radius=0.055, height=WHEEL_WIDTH + 0.004, sections=24)
    to_y = trimesh.transformations.rotation_matrix(math.pi / 2, (1, 0, 0))
    tyre.apply_transform(to_y)
    hub.apply_transform(to_y)
    return {"wheel_tyre": tyre, "wheel_hub": hub}


def sensor_meshes() -> dict[str, trimesh.Trimesh]:
    # D435: 90 x 25 x 25 mm bar, lenses on its +x face; link frame = optical centre, x forward
    cam = chamfered_box((0.025, 0.090, 0.025), 0.004)
    cam.apply_translation((-0.0125, 0, 0))
    lenses = []
    for y in (-0.025, 0.0, 0.025):
        lens = trimesh.creation.cylinder(radius=0.006, height=0.003, sections=16)
        lens.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, (0, 1, 0)))
        lens.apply_translation((0.0005, y, 0))
        lenses.append(lens)
    # camera bracket down to the deck
    bracket = trimesh.creation.box((0.02, 0.03, MOUNTS["camera_link"]["xyz"][2] - BODY_TOP))
    bracket.apply_translation((-0.02, 0, -(MOUNTS["camera_link"]["xyz"][2] - BODY_TOP) / 2 - 0.0125))
    # LiDAR puck (link frame = scan centre) on a mast down to the deck
    mast_h = MOUNTS["lidar_link"]["xyz"][2] - BODY_TOP - 0.03
    mast = trimesh.creation.cylinder(radius=0.015, height=mast_h, sections=16)
    mast.apply_translation((0, 0, -0.03 - mast_h / 2))
    puck = trimesh.creation.cylinder(radius=0.035, height=0.05, sections=32)
    base = trimesh.creation.box((0.06, 0.06, 0.015))
    base.apply_translation((0, 0, -0.03))
    return {
        "camera_body": trimesh.util.concatenate([cam, bracket]),
        "camera_lens": trimesh.util.concatenate(lenses),
        "lidar": trimesh.util.concatenate([puck, base, mast]),
    }


# ----------------------------------------------------------------------------- URDF

def _inertia_box(m, sx, sy, sz):
    return (m * (sy**2 + sz**2) / 12, m * (sx**2 + sz**2) / 12, m * (sx**2 + sy**2) / 12)


def _visual(mesh: str, color: str, xyz=(0, 0, 0)) -> str:
    r, g, b, a = COLORS[color]
    return (f'    <visual>\n      <origin xyz="{xyz[0]:g} {xyz[1]:g} {xyz[2]:g}" rpy="0 0 0"/>\n'
            f'      <geometry><mesh filename="meshes/{mesh}.obj" scale="1 1 1"/></geometry>\n'
            f'      <material name="{color}"><color rgba="{r:g} {g:g} {b:g} {a:g}"/></material>\n'
            f'    </visual>\n')


def write_urdf() -> str:
    h = BODY_TOP - BODY_BOTTOM
    zc = (BODY_TOP + BODY_BOTTOM) / 2
    ixx, iyy, izz = _inertia_box(CHASSIS_MASS, LENGTH, BODY_WIDTH, h)
    out = ['<?xml version="1.0"?>',
           '<!-- Generated by tools/make_jackal.py from the Clearpath Jackal\'s published numbers. Do not edit. -->',
           '<robot name="jackal">',
           '  <link name="base_link">',
           '    <inertial>',
           '      <origin xyz="0 0 0" rpy="0 0 0"/>',
           f'      <mass value="{CHASSIS_MASS:g}"/>',
           f'      <inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/>',
           '    </inertial>',
           _visual("chassis", "body") + _visual("chassis_accent", "accent").rstrip("\n"),
           '    <collision>',
           f'      <origin xyz="0 0 {zc:g}" rpy="0 0 0"/>',
           f'      <geometry><box size="{LENGTH:g} {BODY_WIDTH:g} {h:g}"/></geometry>',
           '    </collision>',
           '  </link>']
    wr = WHEEL_RADIUS
    iw = (WHEEL_MASS * (3 * wr**2 + WHEEL_WIDTH**2) / 12, WHEEL_MASS * wr**2 / 2)
    for name, sx, sy in (("front_left", 1, 1), ("front_right", 1, -1), ("rear_left", -1, 1), ("rear_right", -1, -1)):
        out += [f'  <link name="{name}_wheel_link">',
                '    <inertial>',
                '      <origin xyz="0 0 0" rpy="0 0 0"/>',
                f'      <mass value="{WHEEL_MASS:g}"/>',
                f'      <inertia ixx="{iw[0]:.6g}" ixy="0" ixz="0" iyy="{iw[1]:.6g}" iyz="0" izz="{iw[0]:.6g}"/>',
                '    </inertial>',
                _visual("wheel_tyre", "tyre") + _visual("wheel_hub", "hub").rstrip("\n"),
                '    <collision>',
                '      <origin xyz="0 0 0" rpy="0 0 0"/>',
                f'      <geometry><sphere radius="{wr:g}"/></geometry>',
                '    </collision>',
                '  </link>',
                f'  <joint name="{name}_wheel_joint" type="continuous">',
                '    <parent link="base_link"/>',
                f'    <child link="{name}_wheel_link"/>',
                f'    <origin xyz="{sx * WHEELBASE / 2:g} {sy * TRACK / 2:g} 0" rpy="0 0 0"/>',
                '    <axis xyz="0 1 0"/>',
                '    <limit effort="40" velocity="30"/>',
                '    <dynamics damping="0.0" friction="0.0"/>',
                '  </joint>']
    for link, visuals in (("camera_link", [("camera_body", "sensor"), ("camera_lens", "lens")]),
                          ("lidar_link", [("lidar", "sensor")])):
        m = MOUNTS[link]
        out += [f'  <link name="{link}">',
                '    <inertial><mass value="0.05"/>'
                '<inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>',
                "".join(_visual(v, c) for v, c in visuals).rstrip("\n"),
                '  </link>',
                f'  <joint name="{link[:-5]}_joint" type="fixed">',
                '    <parent link="base_link"/>',
                f'    <child link="{link}"/>',
                f'    <origin xyz="{m["xyz"][0]:g} {m["xyz"][1]:g} {m["xyz"][2]:g}" '
                f'rpy="{m["rpy"][0]:g} {m["rpy"][1]:.6g} {m["rpy"][2]:g}"/>',
                '  </joint>']
    out.append('</robot>')
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "assets" / "jackal"))
    args = ap.parse_args(argv)
    out = Path(args.out)
    (out / "meshes").mkdir(parents=True, exist_ok=True)
    meshes = {**chassis_meshes(), **wheel_meshes(), **sensor_meshes()}
    for name, mesh in meshes.items():
        mesh.merge_vertices()
        data = trimesh.exchange.obj.export_obj(mesh, include_normals=True, include_texture=False,
                                               include_color=False, digits=5, header=None)
        (out / "meshes" / f"{name}.obj").write_text(data)
    (out / "jackal.urdf").write_text(write_urdf())
    print(f"wrote {out / 'jackal.urdf'} and {len(meshes)} meshes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
