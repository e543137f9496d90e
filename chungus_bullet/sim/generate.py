"""Procedural world generators: forest, warehouse, lot, dark_lot (paper Sec. III-E).

    spec = generate_world("lot", seed=0)          # a checked WorldSpec (save it with save_world)

Every random draw comes from `SeedTree(seed)` streams (no global RNG), so the same kind and seed
give the same spec, byte for byte once saved. Each world is built around its tasks: hazards are
put on the straight lines between the start and the waypoints (low solid obstacles under the
LiDAR's scan plane, tall grass, soft and impassable ground), then the scenery is scattered.
Every task is checked (`check_task`): a route exists on the ground truth, and driving straight at
the waypoints meets a solid obstacle or impassable ground, with a low obstacle (and tall grass and
soft ground, where the world has them) near the straight line; a route also exists with obstacles
inflated by CLEARANCE_RADIUS (room to steer, not only to squeeze through). A layout that fails is re-sampled
from the next attempt's sub-seed; an unchecked task is never returned.
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import UserError
from ..seeding import SeedTree
from .layout import Layout, along, dist_to_polyline, grass_patch, mud_pit, rnd, route_keepout
from .taskcheck import CLEARANCE_RADIUS, check_task
from .worldspec import Task, TerrainMap

GENERATED_KINDS = ("forest", "warehouse", "lot", "dark_lot")
MAX_ATTEMPTS = 24


# ----------------------------------------------------------------------------- forest

def _forest(rng: np.random.Generator, seed: int) -> Layout:
    L = Layout("forest", seed, (-30.0, -30.0, 30.0, 30.0), "short_grass", rng)
    j = lambda s: float(rng.uniform(-s, s))                       # noqa: E731
    S = (-20 + j(2), -19 + j(2))
    W = [(-8 + j(2), -8 + j(2)), (4 + j(2), 3 + j(2)), (16 + j(2), 13 + j(2))]
    route = [S, *W]
    # trails: a dirt track roughly along the route and one crossing it
    trail = [list(S)]
    for a, b in zip(route[:-1], route[1:]):
        mid = np.add(a, b) / 2 + rng.normal(0, 2.5, 2)
        trail += [mid.tolist(), list(b)]
    L.zone("dirt", "polyline", points=[[rnd(x), rnd(y)] for x, y in trail], width=rnd(rng.uniform(1.4, 2.0)))
    cross = [[-28.0, rnd(8 + j(4))], [rnd(-8 + j(3)), rnd(14 + j(3))], [rnd(10 + j(3)), rnd(26 + j(2))]]
    L.zone("dirt", "polyline", points=cross, width=1.4)
    # forest floor: irregular patches of leaf litter (dirt) under the trees, painted first
    for _ in range(6):
        cx, cy = rng.uniform(-26, 26, 2)
        n = 10
        ang = np.sort(rng.uniform(0, 2 * math.pi, n))
        rad = rng.uniform(3.0, 7.0) * rng.uniform(0.6, 1.2, n)
        L.zone("dirt", "polygon", points=[[rnd(cx + a * math.cos(t)), rnd(cy + a * math.sin(t))] for a, t in zip(rad, ang)])
    # off-route scenery zones (later zones paint on top)
    for _ in range(3):
        x, y = rng.uniform(-26, 26, 2)
        if dist_to_polyline(x, y, route) > 8:
            L.zone("gravel" if rng.random() < 0.3 else "dirt", "circle", center=[rnd(x), rnd(y)],
                   radius=rnd(rng.uniform(1.5, 3.5)))
    route_keepout(L, route, 2.2)

    tree_meshes = [L.mesh(f"tree_{k}_{i}", "tree", {"kind": k}) for k in ("oak", "pine", "birch", "maple") for i in range(2)]
    rock_meshes = [L.mesh(f"rock_{i}", "rock", {"radius": rnd(rng.uniform(0.3, 0.55)), "height": rnd(rng.uniform(0.2, 0.32))})
                   for i in range(4)]
    log_meshes = [L.mesh(f"log_{i}", "log", {"length": rnd(rng.uniform(2.2, 3.2)), "radius": rnd(rng.uniform(0.13, 0.17))})
                  for i in range(3)]
    bush_meshes = [L.mesh(f"bush_{i}", "bush", {"radius": rnd(rng.uniform(0.55, 0.85)), "height": rnd(rng.uniform(0.8, 1.2))})
                   for i in range(3)]

    # hazards on the legs (shuffled per seed): every leg gets two of them
    hazards = ["log", "grass", "mud", "rocks", "water", "log2"]
    order = [hazards[i] for i in rng.permutation(len(hazards))]
    if "grass" not in order[:4]:   # keep the clearing on one of the first two legs
        order.remove("grass")
        order.insert(int(rng.integers(0, 3)), "grass")
    slots = [(0, 0.33), (0, 0.7), (1, 0.35), (1, 0.72), (2, 0.35), (2, 0.7)]
    for (leg, t), hz in zip(slots, order):
        a, b = route[leg], route[leg + 1]
        x, y, h = along(a, b, t + j(0.05), j(0.4))
        if hz in ("log", "log2"):
            m = log_meshes[int(rng.integers(len(log_meshes)))]
            L.add("log", m, x, y, h + math.pi / 2 + j(0.35), radius=1.4)
            if rng.random() < 0.6:   # a rock beside it
                ox, oy, _ = along(a, b, t + 0.03, 1.8 * (1 if rng.random() < 0.5 else -1))
                L.add("rock", rock_meshes[int(rng.integers(4))], ox, oy, j(3), radius=0.5)
        elif hz == "rocks":
            for o in (-0.9, 0.0, 0.9)[: int(rng.integers(2, 4))]:
                ox, oy, _ = along(a, b, t + j(0.01), o + j(0.15))
                L.add("rock", rock_meshes[int(rng.integers(4))], ox, oy, j(3), radius=0.5)
        elif hz == "grass":
            sx, sy = rng.uniform(5, 7), rng.uniform(7, 10)
            grass_patch(L, f"grass_{leg}_{int(t * 100)}", x, y, sx, sy, h)
            # low obstacles hidden at the clearing's flanks, where a LiDAR detour goes
            for side in (-1, 1):
                ox, oy, _ = along(a, b, t, side * (sy / 2 + 1.2))
                if rng.random() < 0.5:
                    L.add("log", log_meshes[int(rng.integers(3))], ox, oy, h + j(0.3), radius=1.2)
                else:
                    L.add("rock", rock_meshes[int(rng.integers(4))], ox, oy, j(3), radius=0.5)
        elif hz == "mud":
            mud_pit(L, x, y, rng.uniform(2.2, 3.0))
        elif hz == "water":
            mud_pit(L, x, y, rng.uniform(1.8, 2.5), water=True)
    # a tall-grass clearing off the route and another mud patch, as scenery
    for _ in range(2):
        for _ in range(30):
            x, y = rng.uniform(-25, 25, 2)
            if dist_to_polyline(x, y, route) > 7 and L.is_free(x, y, 4):
                grass_patch(L, f"grass_extra_{len(L.objects)}", x, y, rng.uniform(4, 7), rng.uniform(4, 7),
                            rng.uniform(0, math.pi))
                break
    for _ in range(2):
        for _ in range(30):
            x, y = rng.uniform(-26, 26, 2)
            if dist_to_polyline(x, y, route) > 5 and L.is_free(x, y, 3):
                mud_pit(L, x, y, rng.uniform(1.5, 2.5), deep=rng.random() < 0.5)
                break

    region = lambda: (float(rng.uniform(-29, 29)), float(rng.uniform(-29, 29)))   # noqa: E731
    not_on_line = lambda x, y: dist_to_polyline(x, y, route) > 1.6              # noqa: E731
    for x, y in L.scatter(85, 1.2, region, not_on_line):
        m = tree_meshes[int(rng.integers(len(tree_meshes)))]
        L.add("tree", m, x, y, rng.uniform(-math.pi, math.pi), scale=rnd(rng.choice([0.85, 1.0, 1.15]), 2), radius=1.2)
    for x, y in L.scatter(24, 0.9, region, not_on_line):
        L.add("bush", bush_meshes[int(rng.integers(3))], x, y, rng.uniform(-math.pi, math.pi), radius=0.9)
    # undergrowth: small bushes at the feet of trees
    small = L.mesh("bush_small", "bush", {"radius": 0.45, "height": 0.6})
    trees_xy = [(o.pose[0], o.pose[1]) for o in L.objects if o.cls == "tree"]
    for k in rng.permutation(len(trees_xy))[:14]:
        tx, ty = trees_xy[int(k)]
        a = rng.uniform(0, 2 * math.pi)
        x, y = tx + 0.75 * math.cos(a), ty + 0.75 * math.sin(a)
        others = [(ox, oy, r) for ox, oy, r in L.occupied if (ox - tx) ** 2 + (oy - ty) ** 2 > 1e-6]
        free = all((x - ox) ** 2 + (y - oy) ** 2 >= (0.5 + r) ** 2 for ox, oy, r in others + L.keepout)
        if free and not_on_line(x, y):
            L.add("bush", small, x, y, rng.uniform(-math.pi, math.pi), radius=0.5)
    for x, y in L.scatter(14, 0.5, region):
        L.add("rock", rock_meshes[int(rng.integers(4))], x, y, rng.uniform(-math.pi, math.pi), radius=0.5)
    for x, y in L.scatter(5, 1.3, region):
        L.add("log", log_meshes[int(rng.integers(3))], x, y, rng.uniform(-math.pi, math.pi), radius=1.3)

    yaw0 = math.atan2(W[0][1] - S[1], W[0][0] - S[0])
    L.tasks.append(Task("forest", (rnd(S[0]), rnd(S[1]), rnd(yaw0, 4)), tuple((rnd(x), rnd(y)) for x, y in W), 1.0))
    L.lighting = {"ambient": 0.5, "diffuse": 0.7, "specular": 0.05, "sun_direction": [0.4, 0.25, 1.0],
                  "sky_color": [0.62, 0.72, 0.84], "night": False, "flashlight": None, "street_lights": [],
                  "noise": {"read_std": 0.004, "shot": 0.004}}
    return L


# ----------------------------------------------------------------------------- warehouse

def _warehouse(rng: np.random.Generator, seed: int) -> Layout:
    xmin, ymin, xmax, ymax = -22.0, -16.0, 22.0, 16.0
    L = Layout("warehouse", seed, (xmin, ymin, xmax, ymax), "concrete", rng)
    j = lambda s: float(rng.uniform(-s, s))                      # noqa: E731
    wall_h, t = 6.0, 0.3
    # building shell: four walls and a ceiling (the ceiling is above everything, class wall)
    wx = L.mesh("wall_x", "wall", {"length": xmax - xmin, "height": wall_h, "thickness": t})
    wy = L.mesh("wall_y", "wall", {"length": ymax - ymin - 2 * t, "height": wall_h, "thickness": t})
    L.add("wall", wx, 0.0, ymin + t / 2, 0.0)
    L.add("wall", wx, 0.0, ymax - t / 2, math.pi)
    L.add("wall", wy, xmin + t / 2, 0.0, math.pi / 2)
    L.add("wall", wy, xmax - t / 2, 0.0, -math.pi / 2)
    ceil = L.mesh("ceiling", "cuboid", {"size": [xmax - xmin, ymax - ymin, 0.2], "material": "dark_steel"})
    L.add("wall", ceil, 0.0, 0.0, 0.0, z=wall_h)
    # shelving: 3 blocks along x of 5 rows; aisles between rows
    shelf_len, depth = 8.0, 1.1
    block_x = [-15.0, -4.5, 6.0]
    rows_y = [-11.0, -5.75, -0.5, 4.75, 10.0]
    shelves = [L.mesh(f"shelf_{i}", "shelf", {"length": shelf_len, "depth": depth, "height": 2.6 + 0.2 * i, "levels": 4})
               for i in range(3)]
    for bx in block_x:
        for ry in rows_y:
            L.add("shelf", shelves[int(rng.integers(3))], bx, ry, 0.0 if rng.random() < 0.5 else math.pi)
            L.occupied.append((bx, ry, 0.0))
    # painted lines: aisle edges (yellow), the staging area frame, walkway (white, dashed)
    yellow, white = [0.9, 0.75, 0.1], [0.92, 0.92, 0.9]
    for bx in block_x:
        for ry in rows_y:
            for s in (-1, 1):
                yl = ry + s * (depth / 2 + 0.35)
                L.markings.append({"shape": "polyline", "points": [[bx - shelf_len / 2, rnd(yl)], [bx + shelf_len / 2, rnd(yl)]],
                                   "width": 0.1, "color": yellow})
    L.markings.append({"shape": "polyline", "points": [[11.0, -14.5], [20.5, -14.5], [20.5, 14.5], [11.0, 14.5], [11.0, -14.5]],
                       "width": 0.12, "color": yellow})
    for k in range(14):
        y0 = -14 + 2.0 * k
        L.markings.append({"shape": "polyline", "points": [[-20.8, y0], [-20.8, y0 + 1.0]], "width": 0.1, "color": white})
    for x0 in np.arange(12.0, 20.0, 2.6):
        L.markings.append({"shape": "polyline", "points": [[rnd(x0), -14.5], [rnd(x0), -11.0]], "width": 0.08, "color": white})
    # task: along an aisle to the staging area, then up through it
    aisles = [(a + b) / 2 for a, b in zip(rows_y[:-1], rows_y[1:])]
    ia = int(rng.integers(0, 2))
    ya = aisles[ia] + j(0.2)
    S = (-19.5 + j(0.5), ya)
    W1 = (13.0 + j(1.0), ya + j(0.4))
    W2 = (17.5 + j(1.0), ya + 11.0 + j(1.0))
    route = [S, W1, W2]
    route_keepout(L, route, 1.6)
    pallet = [L.mesh(f"pallet_{i}", "pallet", {}) for i in range(2)]
    # stacks >= 2 high: above the LiDAR plane (0.40 m)
    boxes = [L.mesh(f"box_{i}", "box", {"size": [rnd(rng.uniform(0.5, 0.8)), rnd(rng.uniform(0.4, 0.6)),
                                                 rnd(rng.uniform(0.35, 0.55))],
                                        "stack": int(rng.integers(2, 4))}) for i in range(4)]
    # hazards in the aisle on the straight line: a loaded pallet (its boxes rise into the LiDAR
    # plane), a spill, a box stack; an empty pallet (under the LiDAR plane) at the aisle's side, so
    # the aisle has a low obstacle but the LiDAR baseline can get through (as in the paper, LiDAR
    # succeeds in the warehouse and fails where low obstacles block the way)
    x, y, h = along(S, W1, 0.2 + j(0.04), j(0.25))
    load = L.mesh("pallet_load", "box", {"size": [1.16, 0.78, 0.45], "stack": 2})     # a full-pallet load
    yaw = h + math.pi / 2 * int(rng.integers(2)) + j(0.1)
    L.add("pallet", pallet[int(rng.integers(2))], x, y, yaw, radius=0.8)
    L.add("box", load, x, y, yaw, z=0.144)
    side = 1.0 if rng.random() < 0.5 else -1.0
    x, y, h = along(S, W1, 0.52 + j(0.04), side * (1.45 + j(0.05)))
    L.add("pallet", pallet[int(rng.integers(2))], x, y, h + j(0.1), radius=0.5)
    x, y, h = along(S, W1, 0.36 + j(0.03), j(0.3))
    L.zone("spill", "circle", center=[rnd(x), rnd(y)], radius=rnd(rng.uniform(0.7, 1.0)))
    x, y, h = along(S, W1, 0.7 + j(0.03), j(0.3))
    L.add("box", boxes[int(rng.integers(4))], x, y, j(0.3), radius=0.6)
    x, y, h = along(W1, W2, 0.45 + j(0.05), j(0.3))
    yaw = h + math.pi / 2 + j(0.1)
    L.add("pallet", pallet[0], x, y, yaw, radius=0.8)
    L.add("box", load, x, y, yaw, z=0.144)
    x, y, h = along(W1, W2, 0.75 + j(0.05), j(0.3))
    L.zone("spill", "polygon", points=[[rnd(x + 0.9 * math.cos(a) * rng.uniform(0.6, 1.3)),
                                        rnd(y + 0.9 * math.sin(a) * rng.uniform(0.6, 1.3))]
                                       for a in np.linspace(0, 2 * math.pi, 9, endpoint=False)])
    # more clutter: pallets and boxes in other aisles and the staging area, spills
    def region_aisle():
        return float(rng.uniform(-19.5, 10.0)), float(aisles[int(rng.integers(len(aisles)))] + rng.uniform(-0.6, 0.6))
    def region_stage():
        return float(rng.uniform(12.0, 20.0)), float(rng.uniform(-14.0, 14.0))
    # (empty pallets stay off the task's straight line: what blocks it must be LiDAR-visible)
    for x, y in L.scatter(6, 0.8, region_aisle, lambda x, y: dist_to_polyline(x, y, route) > 1.6):
        L.add("pallet", pallet[int(rng.integers(2))], x, y, math.pi / 2 * int(rng.integers(2)) + j(0.1), radius=0.8)
    for x, y in L.scatter(10, 0.9, region_stage):
        yaw = math.pi / 2 * int(rng.integers(2)) + j(0.1)
        L.add("pallet", pallet[int(rng.integers(2))], x, y, yaw, radius=0.9)
        if rng.random() < 0.6:
            L.add("box", boxes[int(rng.integers(4))], x, y, yaw + j(0.1), z=0.144)
    for x, y in L.scatter(6, 0.6, region_stage):
        L.add("box", boxes[int(rng.integers(4))], x, y, j(3), radius=0.6)
    for x, y in L.scatter(4, 0.6, region_aisle):
        L.add("box", boxes[int(rng.integers(4))], x, y, j(3), radius=0.6)
    for _ in range(4):
        x, y = region_aisle() if rng.random() < 0.6 else region_stage()
        L.zone("spill", "circle", center=[rnd(x), rnd(y)], radius=rnd(rng.uniform(0.5, 1.1)))
    L.tasks.append(Task("warehouse", (rnd(S[0]), rnd(S[1]), 0.0), ((rnd(W1[0]), rnd(W1[1])), (rnd(W2[0]), rnd(W2[1]))), 1.0))
    # indoor: light from the ceiling panels, so no sun shadows (the roof would shadow everything)
    L.lighting = {"ambient": 0.6, "diffuse": 0.45, "specular": 0.15, "sun_direction": [0.1, 0.2, 1.0],
                  "sky_color": [0.25, 0.25, 0.27], "night": False, "flashlight": None, "street_lights": [],
                  "shadow": False, "noise": {"read_std": 0.008, "shot": 0.008}}
    return L


# ----------------------------------------------------------------------------- lot

LOT_BAY_W, LOT_BAY_D = 2.6, 5.2


def _lot(rng: np.random.Generator, seed: int, night: bool = False) -> Layout:
    L = Layout("dark_lot" if night else "lot", seed, (-30.0, -30.0, 30.0, 30.0), "short_grass", rng)
    j = lambda s: float(rng.uniform(-s, s))                      # noqa: E731
    curb_x = 9.0
    L.zone("asphalt", "rect", center=[-10.5, 0.0], size=[39.0, 60.0], yaw=0.0)
    L.zone("concrete", "rect", center=[curb_x + 1.2, 0.0], size=[2.1, 60.0], yaw=0.0)
    # two double rows of bays (back to back), bays along y, cars facing +-x; one cross gap each
    rows_x = [-19.0, -3.0]
    gaps = [(8.0 + j(3), 14.0), (-12.0 + j(3), 14.0)]
    gaps = [(g0, g0 + 5.6) for g0, _ in gaps]
    bay_y = np.arange(-24.7, 24.8, LOT_BAY_W)            # bay centres
    white = [0.93, 0.93, 0.9]
    block = L.mesh("parking_block", "parking_block", {})
    car_meshes = [L.mesh(f"car_{i}", "car", {}) for i in range(6)]
    pole = L.mesh("light_pole", "pole", {"height": 6.5})
    street_lights = []
    for rx, (g0, g1) in zip(rows_x, gaps):
        L.markings.append({"shape": "polyline", "points": [[rx, -26.0], [rx, rnd(g0)]], "width": 0.12, "color": white})
        L.markings.append({"shape": "polyline", "points": [[rx, rnd(g1)], [rx, 26.0]], "width": 0.12, "color": white})
        for side in (-1, 1):
            xo = rx + side * LOT_BAY_D
            for _k, yc in enumerate(bay_y):
                y0, y1 = yc - LOT_BAY_W / 2, yc + LOT_BAY_W / 2
                if y1 > g0 and y0 < g1:
                    continue
                for yl in (y0, y1):
                    L.markings.append({"shape": "polyline", "points": [[rnd(rx), rnd(yl)], [rnd(xo), rnd(yl)]],
                                       "width": 0.1, "color": white})
                u = rng.random()
                bx = rx + side * 0.75
                if u < 0.8:
                    L.add("parking_block", block, rnd(bx), rnd(yc + j(0.1)), math.pi / 2 + j(0.04))
                if rng.random() < 0.55:
                    cx = rx + side * (0.8 + 2.3 + j(0.15))
                    L.add("car", car_meshes[int(rng.integers(len(car_meshes)))], rnd(cx), rnd(yc + j(0.15)),
                          (math.pi if side > 0 else 0.0) + j(0.05))
                    L.occupied.append((cx, yc, 1.2))
        for py in (-18.0, 0.0 if not (g0 < 0 < g1) else 4.0, 19.0):
            if g0 - 1 < py < g1 + 1:
                py = g1 + 2.0
            yaw = math.pi / 2
            L.add("pole", pole, rx, rnd(py + 1.3), yaw)      # between two bays' blocks
            street_lights.append({"position": [rx + 1.2 * math.cos(yaw), rnd(py + 1.3 + 1.2 * math.sin(yaw)), 6.74],
                                  "radius": 9.0, "intensity": 1.0})
    # lane markings: dashed white centre lines (the lot's paint is white; yellow is the parking
    # blocks' safety paint and the curb is painted red, so the low obstacles are visible as such)
    for lx in (-27.5, -11.0, 5.0):
        for y0 in np.arange(-27.0, 27.0, 3.0):
            L.markings.append({"shape": "polyline", "points": [[lx, rnd(y0)], [lx, rnd(y0 + 1.5)]], "width": 0.1, "color": white})
    # curb between the lot and the sidewalk, with two openings (ramps)
    opens = [(-19.0 + j(2), 2.6), (16.0 + j(2), 2.6)]
    edges = [-30.0]
    for oc, ow in opens:
        edges += [oc - ow / 2, oc + ow / 2]
    edges.append(30.0)
    for k in range(0, len(edges), 2):
        y0, y1 = edges[k], edges[k + 1]
        ln = y1 - y0
        n = max(1, int(math.ceil(ln / 12.0)))
        for i in range(n):
            a, b = y0 + i * ln / n, y0 + (i + 1) * ln / n
            m = L.mesh(f"curb_{rnd(b - a, 2)}", "curb", {"length": rnd(b - a, 2)})
            L.add("curb", m, curb_x, rnd((a + b) / 2), math.pi / 2)
    # the park: footpaths from the curb openings, trees, bushes, tall grass, mud, a pond
    park = (11.5, 29.5)
    S = (-27.0 + j(1.0), -2.0 + j(4.0))
    G = (21.0 + j(2.0), S[1] + 7.0 + j(5.0))
    Ss = (-11.0 + j(1.0), 27.2 + j(0.6))       # north end of the middle lane, clear of the cars
    Gs = (20.0 + j(2.0), -6.0 + j(3.0))
    route, route_s = [S, G], [Ss, Gs]
    for oc, _ in opens:
        pts = [[curb_x + 1.0, rnd(oc)], [rnd(15 + j(1)), rnd(oc + j(3))], [rnd(22 + j(2)), rnd(oc * 0.4 + j(3))],
               [rnd(27.0), rnd(j(6))]]
        L.zone("dirt", "polyline", points=pts, width=1.5)
    route_keepout(L, route + route_s, 2.0)
    # hazards near the lot task's line in the park: tall grass across the line before the goal, mud beside it
    x, y, h = along(S, G, 0.86 + j(0.03), j(0.3))
    grass_patch(L, "grass_lot", min(x, 26.0), y, rng.uniform(3.5, 4.5), rng.uniform(7.0, 9.0), 0.0 + j(0.2))
    x, y, h = along(S, G, 0.74 + j(0.02), (2.2 + j(0.5)) * (1 if rng.random() < 0.5 else -1))
    mud_pit(L, max(x, park[0] + 2.5), y, rng.uniform(1.6, 2.1))
    # and for the star task
    x, y, h = along(Ss, Gs, 0.86 + j(0.02), j(0.3))
    if x > park[0] + 2.5:
        grass_patch(L, "grass_star", x, y, rng.uniform(4.0, 5.0), rng.uniform(6.0, 8.0), h + math.pi / 2)
    x, y, h = along(Ss, Gs, 0.92 + j(0.02), j(0.3))
    mud_pit(L, max(x, park[0] + 2.5), y, rng.uniform(1.5, 1.9))
    # pond somewhere else in the park
    for _ in range(30):
        x, y = rng.uniform(park[0] + 4, park[1] - 4), rng.uniform(-26, 26)
        if L.is_free(x, y, 3.5) and dist_to_polyline(x, y, route) > 4 and dist_to_polyline(x, y, route_s) > 4:
            mud_pit(L, x, y, rng.uniform(2.5, 3.5), water=True)
            break
    rock_meshes = [L.mesh(f"rock_{i}", "rock", {"radius": rnd(rng.uniform(0.3, 0.5)), "height": rnd(rng.uniform(0.2, 0.32))})
                   for i in range(3)]
    # low obstacles in the park beside the lines (a LiDAR detour meets them)
    for rt in (route, route_s):
        for tt in (0.8, 0.93):
            for side in (-1, 1):
                x, y, _ = along(rt[0], rt[1], tt + j(0.02), side * rng.uniform(1.5, 3.0))
                if x > park[0] + 0.5 and L.is_free(x, y, 0.5):
                    L.add("rock", rock_meshes[int(rng.integers(3))], x, y, j(3), radius=0.5)
    trees = [L.mesh(f"tree_{k}_{i}", "tree", {"kind": k}) for k in ("oak", "maple", "birch", "pine") for i in range(2)]
    bushes = [L.mesh(f"bush_{i}", "bush", {"radius": rnd(rng.uniform(0.6, 0.8))}) for i in range(2)]
    logm = L.mesh("log_0", "log", {"length": 2.4})
    region = lambda: (float(rng.uniform(park[0] + 1.0, park[1])), float(rng.uniform(-29.0, 29.0)))   # noqa: E731
    away = lambda x, y: dist_to_polyline(x, y, route) > 1.6 and dist_to_polyline(x, y, route_s) > 1.6  # noqa: E731
    for x, y in L.scatter(34, 1.4, region, away):
        L.add("tree", trees[int(rng.integers(len(trees)))], x, y, rng.uniform(-math.pi, math.pi),
              scale=rnd(rng.choice([0.9, 1.0, 1.1]), 2), radius=1.4)
    for x, y in L.scatter(10, 0.9, region, away):
        L.add("bush", bushes[int(rng.integers(2))], x, y, rng.uniform(-math.pi, math.pi), radius=0.9)
    for x, y in L.scatter(5, 0.5, region):
        L.add("rock", rock_meshes[int(rng.integers(3))], x, y, rng.uniform(-math.pi, math.pi), radius=0.5)
    for x, y in L.scatter(2, 1.3, region, away):
        L.add("log", logm, x, y, rng.uniform(-math.pi, math.pi), radius=1.3)
    # park light poles along the path
    for oc, _ in opens[:1]:
        L.add("pole", pole, curb_x + 1.6, rnd(oc + 3.5), 0.0)
        street_lights.append({"position": [curb_x + 2.8, rnd(oc + 3.5), 6.74], "radius": 9.0, "intensity": 1.0})

    def yaw(a, b):
        return rnd(math.atan2(b[1] - a[1], b[0] - a[0]), 4)

    task = Task("dark_lot" if night else "lot", (rnd(S[0]), rnd(S[1]), yaw(S, G)), ((rnd(G[0]), rnd(G[1])),), 1.0)
    star = Task("dark_lot_star", (rnd(Ss[0]), rnd(Ss[1]), yaw(Ss, Gs)), ((rnd(Gs[0]), rnd(Gs[1])),), 1.0)
    L.tasks = [task, star]        # the lot keeps only the first (see generate_world)
    if night:
        L.lighting = {"ambient": 0.02, "diffuse": 0.05, "specular": 0.0, "sun_direction": [0.2, 0.1, 1.0],
                      "sky_color": [0.01, 0.012, 0.02], "night": True,
                      "flashlight": {"range": 10.0, "half_angle": 0.5, "intensity": 1.0},
                      "street_lights": street_lights, "noise": {"read_std": 0.03, "shot": 0.04}}
    else:
        L.lighting = {"ambient": 0.55, "diffuse": 0.65, "specular": 0.1, "sun_direction": [-0.3, 0.4, 1.0],
                      "sky_color": [0.6, 0.72, 0.9], "night": False, "flashlight": None,
                      "street_lights": [], "noise": {"read_std": 0.004, "shot": 0.004}}
    return L


# ----------------------------------------------------------------------------- entry point

_BUILDERS = {
    "forest": lambda rng, seed: _forest(rng, seed),
    "warehouse": lambda rng, seed: _warehouse(rng, seed),
    "lot": lambda rng, seed: _lot(rng, seed, night=False),
    "dark_lot": lambda rng, seed: _lot(rng, seed, night=True),
}


def generate_world(kind: str, seed: int = 0, return_checks: bool = False):
    """A checked world of `kind` from `seed` (deterministic). With `return_checks`, also the
    `TaskCheck` of every task (with the planner's path)."""
    from . import planner

    if kind not in GENERATED_KINDS:
        raise UserError(f"unknown world kind {kind!r} (known: {', '.join(GENERATED_KINDS)})")
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise UserError(f"seed must be a non-negative integer, got {seed!r}")
    layout_kind = "lot" if kind == "dark_lot" else kind     # the dark lot is the lot's layout
    tree = SeedTree(int(seed))
    reasons = []
    for attempt in range(MAX_ATTEMPTS):
        rng = tree.generator(f"worldgen/{layout_kind}/attempt{attempt}")
        L = _BUILDERS[kind](rng, int(seed))
        spec = L.spec(kind)
        terrain = TerrainMap(spec)
        grid = planner.plan_grid(spec, terrain=terrain)
        wide = planner.plan_grid(spec, robot_radius=CLEARANCE_RADIUS, terrain=terrain)
        checks = [check_task(spec, t, grid, terrain, wide_grid=wide) for t in spec.tasks]
        if all(c.ok for c in checks):
            if kind == "lot":
                spec.tasks = spec.tasks[:1]
                checks = checks[:1]
            return (spec, checks) if return_checks else spec
        reasons.append("; ".join(f"{t.name}: {c.reason}" for t, c in zip(spec.tasks, checks) if not c.ok))
    raise RuntimeError(f"no valid {kind} world for seed {seed} in {MAX_ATTEMPTS} attempts: {reasons[-1]}")
