"""Big CHUNGUS dataset: frames driven through the four worlds + sparse pair labels from the GT.

    make_dataset(DatasetConfig(images=4858, seed=0), "data/big")   # `chungus-bullet dataset make`
    ds = Dataset.load("data/big")

Worlds: for each environment (forest, warehouse, lot, dark_lot) `worlds_per_env` freshly generated
worlds (seeds drawn from the dataset seed, >= 1000, never the presets' seed 0). In each world a
cheap scripted driver wanders over the planner grid's free cells (heading random walk with
look-ahead obstacle avoidance) and one camera frame is rendered every `spacing` metres
(`Simulator.camera_at`, no physics stepping). Whole trajectories go to one split, and a
validation frame within `dup_distance` metres and `dup_angle` radians of any training frame of the
same world is dropped, so validation frames are not near-duplicates of training frames. Sizes:
`images` in all, `val_images` of them validation (the paper's 4000 / 858 by default), split
evenly over the environments.

Labels (paper Sec. IV, reference CSV via labels.write_csv): per image `pixels_per_image`
random labelled pixels (never sky, never the robot itself); intra-image pairs between all of them
and `cross_pairs` cross-image pairs with a labelled pixel of a random other image of the same
split; t from the ground truth, equal when within labels.EQUAL_TOLERANCE.

Layout: images/NAME.png (RGB), gt/NAME.png (uint8: round(250 * traversability), 255 = sky /
not labelable), frames.csv (name, env, world_seed, trajectory, frame, split, x, y, yaw),
labels_train.csv, labels_val.csv, meta.json.
"""
from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np

from ..errors import UserError
from ..labels import EQUAL_TOLERANCE, PairLabel, read_csv, relation_from_values, write_csv
from ..seeding import SeedTree

ENVIRONMENTS = ("forest", "warehouse", "lot", "dark_lot")
GT_INVALID = 255
PAPER_IMAGES, PAPER_VAL = 4858, 858


@dataclass(frozen=True)
class DatasetConfig:
    images: int = PAPER_IMAGES
    val_images: int | None = None        # default: the paper's ratio (858 of 4858)
    seed: int = 0
    worlds_per_env: int = 3
    frames_per_trajectory: int = 24
    spacing: float = 1.0                 # [m] between frames along a trajectory
    pixels_per_image: int = 4
    cross_pairs: int = 2
    dup_distance: float = 2.0            # [m] validation frames closer than this ...
    dup_angle: float = 0.8               # [rad] ... and facing within this of a training frame are dropped
    approach_fraction: float = 0.2       # share of trajectories that drive up to a hazard (water, mud,
                                         # an obstacle; 4-5 frames each, ~1/10 of the frames) instead
                                         # of wandering on free ground
    renderer: str = "auto"

    def __post_init__(self):
        if self.images < 8:
            raise UserError(f"--images must be at least 8 (two per environment), got {self.images}")
        if self.val_images is not None and not 4 <= self.val_images < self.images:
            raise UserError("validation images must be at least 4 and fewer than all images")
        if self.seed < 0:
            raise UserError(f"--seed must be a non-negative integer, got {self.seed}")
        if self.worlds_per_env < 1 or self.frames_per_trajectory < 1 or self.spacing <= 0:
            raise UserError("worlds per environment, frames per trajectory and spacing must be positive")
        if not 0.0 <= self.approach_fraction <= 1.0:
            raise UserError("the approach fraction must be in [0, 1]")
        if self.pixels_per_image < 2 or self.cross_pairs < 0:
            raise UserError("pixels per image must be >= 2 and cross pairs >= 0")

    @property
    def n_val(self) -> int:
        if self.val_images is not None:
            return self.val_images
        return max(4, int(round(self.images * PAPER_VAL / PAPER_IMAGES)))


def _split_counts(total: int, n: int = len(ENVIRONMENTS)) -> list[int]:
    base = [total // n] * n
    for i in range(total - sum(base)):
        base[i] += 1
    return base


def world_seed(seed: int, env: str, w: int) -> int:
    return 1000 + SeedTree(seed).int_seed(f"dataset/world/{env}/{w}") % 1_000_000


# ------------------------------------------------------------------------------------ driving

class ScriptedDriver:
    """Heading random walk on a planner grid: steps of `spacing` metres, turning away from blocked
    cells (look-ahead 2 steps), small camera-yaw jitter around the driving direction."""

    def __init__(self, grid, rng: np.random.Generator, spacing: float, margin: float = 1.5):
        self.grid, self.rng, self.spacing = grid, rng, spacing
        free = np.argwhere(~grid.blocked)
        xy = grid.to_world(free)
        xmin = grid.xmin + margin
        ymin = grid.ymin + margin
        xmax = grid.xmin + grid.shape[1] * grid.resolution - margin
        ymax = grid.ymin + grid.shape[0] * grid.resolution - margin
        ok = (xy[:, 0] > xmin) & (xy[:, 0] < xmax) & (xy[:, 1] > ymin) & (xy[:, 1] < ymax)
        self.starts = xy[ok]
        self.bounds = (xmin, ymin, xmax, ymax)

    def _free_segment(self, a, b) -> bool:
        xmin, ymin, xmax, ymax = self.bounds
        for s in np.linspace(0.0, 1.0, 6):
            q = a + s * (b - a)
            if not (xmin < q[0] < xmax and ymin < q[1] < ymax) or not self.grid.free(q):
                return False
        return True

    def trajectory(self, n: int) -> list[tuple[float, float, float]]:
        if len(self.starts) == 0:
            return []
        rng = self.rng
        pos = self.starts[rng.integers(0, len(self.starts))].astype(float)
        heading = float(rng.uniform(-math.pi, math.pi))
        poses = []
        for _ in range(n):
            poses.append((float(pos[0]), float(pos[1]), float(heading + rng.normal(0.0, 0.2))))
            moved = False
            base = heading + rng.normal(0.0, 0.35)
            for turn in (0.0, 0.5, -0.5, 1.0, -1.0, 1.6, -1.6, 2.4, -2.4, math.pi):
                hd = base + turn
                step = np.array([math.cos(hd), math.sin(hd)]) * self.spacing
                if self._free_segment(pos, pos + step) and self._free_segment(pos + step, pos + 2 * step):
                    pos, heading, moved = pos + step, hd, True
                    break
            if not moved:
                break
        return poses


    APPROACH_DISTANCES = (3.0, 2.0, 1.3, 0.7)   # [m] camera to the hazard's edge, one frame each
    INSIDE = -0.4                               # [m] a last frame this far into water / mud

    def approach(self, n: int) -> list[tuple[float, float, float]]:
        """Frames driving straight at a hazard: a terrain cell below 0.5 (water, mud, deep mud)
        or a solid object's footprint, from 3 m to 0.7 m off its edge (and, for terrain, into it).
        The wandering trajectories keep 1.5 m off every hazard, so without these a model never
        sees water or a curb up close - which is exactly what a robot sees before it drives in."""
        g, rng = self.grid, self.rng
        terrain = (g.traversability < 0.5) & ~g.solid
        kinds = [k for k in (terrain, g.solid) if k.any()]
        if not kinds or n < 1:
            return []
        for _ in range(30):
            hazard = kinds[int(rng.integers(0, len(kinds)))]
            cells = np.argwhere(hazard)
            target = g.to_world(cells[int(rng.integers(0, len(cells)))])
            ang = float(rng.uniform(-math.pi, math.pi))
            u = np.array([math.cos(ang), math.sin(ang)])
            # walk out from the target until free ground: that is the hazard's edge along u
            edge = None
            for r in np.arange(0.0, 6.0, g.resolution / 2):
                if not hazard[tuple(g.to_cell(target + r * u))]:
                    edge = target + r * u
                    break
            if edge is None:
                continue
            dists = list(self.APPROACH_DISTANCES) + ([self.INSIDE] if hazard is terrain else [])
            dists = dists[max(0, len(dists) - n):]  # the closest ones when fewer are wanted
            path = [edge + d * u for d in dists]
            xmin, ymin, xmax, ymax = self.bounds
            start = path[0]
            if not (xmin < start[0] < xmax and ymin < start[1] < ymax):
                continue
            # nothing solid between the first frame and the edge
            line = [edge + d * u for d in np.arange(0.3, dists[0] + 1e-9, g.resolution / 2)]
            if any(g.solid[tuple(g.to_cell(q))] for q in line):
                continue
            heading = ang + math.pi                 # facing the target
            return [(float(q[0]), float(q[1]), float(heading + rng.normal(0.0, 0.25))) for q in path]
        return []


def _drop_near_duplicates(val_poses, train_poses, dist: float, angle: float):
    if not train_poses or not val_poses:
        return list(val_poses)
    T = np.asarray(train_poses)
    keep = []
    for p in val_poses:
        d = np.hypot(T[:, 0] - p[0], T[:, 1] - p[1])
        da = np.abs((T[:, 2] - p[2] + math.pi) % (2 * math.pi) - math.pi)
        if not np.any((d < dist) & (da < angle)):
            keep.append(p)
    return keep


def _plan_world(cfg: DatasetConfig, env: str, w: int, grid, n_train: int, n_val: int):
    """Poses of the training and validation trajectories of one world."""
    rng = SeedTree(cfg.seed).generator(f"dataset/drive/{env}/{w}")
    driver = ScriptedDriver(grid, rng, cfg.spacing)
    train, val = [], []
    tries = 0
    n_train_have = 0
    def next_traj(n):
        if cfg.approach_fraction > 0 and rng.random() < cfg.approach_fraction:
            traj = driver.approach(n)
            if traj:
                return traj
        return driver.trajectory(n)

    while n_train_have < n_train and tries < 500:
        tries += 1
        traj = next_traj(min(cfg.frames_per_trajectory, n_train - n_train_have))
        if len(traj) >= min(2, n_train - n_train_have):
            train.append(traj)
            n_train_have += len(traj)
    flat_train = [p for t in train for p in t]
    tries = 0
    n_val_have = 0
    while n_val_have < n_val and tries < 500:
        tries += 1
        traj = next_traj(cfg.frames_per_trajectory)
        traj = _drop_near_duplicates(traj, flat_train, cfg.dup_distance, cfg.dup_angle)
        traj = traj[: n_val - n_val_have]
        if len(traj) >= 1:
            val.append(traj)
            n_val_have += len(traj)
    return train, val


# ------------------------------------------------------------------------------------ labels

def _valid_mask(frame) -> np.ndarray:
    from ..sim.classes import ROBOT_ID, SKY_ID
    ok = ~frame.sky & (frame.class_ids != SKY_ID) & (frame.class_ids != ROBOT_ID)
    return ok


def _gt_png(frame) -> np.ndarray:
    g = np.round(np.clip(frame.traversability, 0, 1) * 250).astype(np.uint8)
    g[~_valid_mask(frame)] = GT_INVALID
    return g


def gt_values(gt_png: np.ndarray) -> np.ndarray:
    """uint8 GT image -> float traversability (nan where not labelable)."""
    v = gt_png.astype(np.float32) / 250.0
    v[gt_png == GT_INVALID] = np.nan
    return v


def _labels_for_split(names, pixels, values, cfg: DatasetConfig, rng) -> list[PairLabel]:
    labels = []
    for i, name in enumerate(names):
        px, vals = pixels[i], values[i]
        for a in range(len(px)):
            for b in range(a + 1, len(px)):
                labels.append(PairLabel(name, int(px[a][0]), int(px[a][1]), name, int(px[b][0]), int(px[b][1]),
                                        relation_from_values(float(vals[a]), float(vals[b]), EQUAL_TOLERANCE)))
        if len(names) > 1:
            for _ in range(cfg.cross_pairs):
                j = int(rng.integers(0, len(names) - 1))
                j = j + 1 if j >= i else j
                a = int(rng.integers(0, len(px)))
                b = int(rng.integers(0, len(pixels[j])))
                labels.append(PairLabel(name, int(px[a][0]), int(px[a][1]), names[j], int(pixels[j][b][0]),
                                        int(pixels[j][b][1]),
                                        relation_from_values(float(vals[a]), float(values[j][b]), EQUAL_TOLERANCE)))
    return labels


# ------------------------------------------------------------------------------------ make

def make_dataset(cfg: DatasetConfig, out_dir, log=print) -> dict:
    from ..sim.generate import generate_world
    from ..sim.planner import plan_grid
    from ..sim.simulator import SimConfig, Simulator

    out = Path(out_dir)
    if out.exists() and any(out.iterdir()):
        raise UserError(f"{out}: exists and is not empty")
    (out / "images").mkdir(parents=True, exist_ok=True)
    (out / "gt").mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    n_val_env = _split_counts(cfg.n_val)
    n_train_env = _split_counts(cfg.images - cfg.n_val)
    rows = []
    per_split = {"train": ([], [], []), "val": ([], [], [])}     # names, pixels, values
    pix_rng = SeedTree(cfg.seed).generator("dataset/pixels")
    n_rendered = 0
    render_s = 0.0
    from ..progress import Progress
    bar = Progress(cfg.images, "dataset make", unit="image")
    for e, env in enumerate(ENVIRONMENTS):
        worlds = min(cfg.worlds_per_env, max(1, min(n_train_env[e], n_val_env[e])))
        tr_w, va_w = _split_counts(n_train_env[e], worlds), _split_counts(n_val_env[e], worlds)
        for w in range(worlds):
            wseed = world_seed(cfg.seed, env, w)
            spec = generate_world(env, wseed)
            grid = plan_grid(spec, robot_radius=0.6)
            train, val = _plan_world(cfg, env, w, grid, tr_w[w], va_w[w])
            sim = Simulator(spec, SimConfig(renderer=cfg.renderer), seed=wseed)
            try:
                sim.reset()
                for split, trajs in (("train", train), ("val", val)):
                    for k, traj in enumerate(trajs):
                        for f, pose in enumerate(traj):
                            tr = time.perf_counter()
                            frame = sim.camera_at(pose)
                            render_s += time.perf_counter() - tr
                            n_rendered += 1
                            bar.update()
                            name = f"{env}_w{w}_{split}{k:03d}_{f:03d}"
                            cv2.imwrite(str(out / "images" / f"{name}.png"), cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR),
                                        [cv2.IMWRITE_PNG_COMPRESSION, 1])
                            g = _gt_png(frame)
                            cv2.imwrite(str(out / "gt" / f"{name}.png"), g, [cv2.IMWRITE_PNG_COMPRESSION, 3])
                            valid = np.argwhere(g != GT_INVALID)
                            if len(valid) == 0:
                                valid = np.argwhere(np.ones_like(g, bool))
                            sel = valid[pix_rng.choice(len(valid), size=cfg.pixels_per_image,
                                                       replace=len(valid) < cfg.pixels_per_image)]
                            px = [(int(c), int(r)) for r, c in sel]
                            vals = [float(frame.traversability[r, c]) for r, c in sel]
                            names_, pixels_, values_ = per_split[split]
                            names_.append(name)
                            pixels_.append(px)
                            values_.append(vals)
                            rows.append([name, env, wseed, f"{split}{k}", f, split, *[round(v, 4) for v in pose]])
            finally:
                sim.close()
            bar.write(f"{env} world {w} (seed {wseed}): {sum(map(len, train))} train + {sum(map(len, val))} val frames "
                      f"[{time.perf_counter() - t0:.0f} s]")
    bar.close()
    lab_rng = SeedTree(cfg.seed).generator("dataset/cross")
    counts = {}
    for split in ("train", "val"):
        names_, pixels_, values_ = per_split[split]
        labels = _labels_for_split(names_, pixels_, values_, cfg, lab_rng)
        write_csv(labels, out / f"labels_{split}.csv")
        counts[split] = {"images": len(names_), "labels": len(labels),
                         "equal": int(sum(l.t == 0 for l in labels))}
    with open(out / "frames.csv", "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["name", "env", "world_seed", "trajectory", "frame", "split", "x", "y", "yaw"])
        wr.writerows(rows)
    meta = {"version": 1, "config": asdict(cfg), "counts": counts, "environments": list(ENVIRONMENTS),
            "seconds": round(time.perf_counter() - t0, 1), "render_seconds": round(render_s, 1),
            "frames": n_rendered}
    (out / "meta.json").write_text(json.dumps(meta, indent=2, sort_keys=True))
    return meta


# ------------------------------------------------------------------------------------ load

@dataclass
class Frame:
    name: str
    env: str
    world_seed: int
    trajectory: str
    index: int
    split: str
    pose: tuple


class Dataset:
    def __init__(self, root, frames: list[Frame], labels: dict):
        self.root = Path(root)
        self.frames = frames
        self.by_name = {f.name: f for f in frames}
        self.labels = labels          # split -> list[PairLabel]

    @classmethod
    def load(cls, root) -> Dataset:
        root = Path(root)
        fpath = root / "frames.csv"
        if not fpath.is_file():
            raise UserError(f"{root}: not a dataset (no frames.csv; make one with `chungus-bullet dataset make`)")
        frames = []
        with open(fpath, newline="") as fh:
            rd = csv.DictReader(fh)
            for r in rd:
                frames.append(Frame(r["name"], r["env"], int(r["world_seed"]), r["trajectory"], int(r["frame"]),
                                    r["split"], (float(r["x"]), float(r["y"]), float(r["yaw"]))))
        labels = {}
        for split in ("train", "val"):
            p = root / f"labels_{split}.csv"
            labels[split] = read_csv(p) if p.is_file() else []
        return cls(root, frames, labels)

    def names(self, split: str | None = None, env: str | None = None) -> list[str]:
        return [f.name for f in self.frames if (split is None or f.split == split) and (env is None or f.env == env)]

    def rgb(self, name: str) -> np.ndarray:
        img = cv2.imread(str(self.root / "images" / f"{name}.png"), cv2.IMREAD_COLOR)
        if img is None:
            raise UserError(f"{self.root}: missing image {name}.png")
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)

    def gt(self, name: str) -> np.ndarray:
        g = cv2.imread(str(self.root / "gt" / f"{name}.png"), cv2.IMREAD_UNCHANGED)
        if g is None:
            raise UserError(f"{self.root}: missing ground truth {name}.png")
        return gt_values(g)

    @property
    def environments(self) -> list[str]:
        seen = []
        for f in self.frames:
            if f.env not in seen:
                seen.append(f.env)
        return seen
