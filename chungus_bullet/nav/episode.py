"""Episode runner: world + task + method + annotator + seed -> EpisodeResult (and an output folder).

    result = run_episode(spec, EpisodeConfig(method="chungus", annotator="oracle", seed=0), out="runs/x")

One control tick (10 Hz, DESIGN.md sections 1 and 5):
    sensors (camera every `perception_every` ticks, LiDAR every tick) -> method's BEV map
    -> waypoint sequencing -> MPPI (the same controller for every method) -> Simulator.step(v, w)

The HiL learner stops the robot (zero twist until it stands still) before it asks; the
labelling and retraining pauses are charged to the episode clock but not to the driving time and
not to the real-time factor. Success = every waypoint reached in order. Failure: a crash
(RobotState.crashed), stuck (the robot stayed within `stuck_radius` for `stuck_time` s of
driving, or the simulator's own stuck flag held for `stuck_time / 4`), or timeout.

The output folder holds result.json, trajectory.png (the BEV map with the path, the waypoints,
where labels were asked and where it failed), with `video` episode.mp4 (camera, prediction
and map side by side), and with `record_novelty` novelty.npz (every frame the HiL learner looked
at, with its class token: tools/diag_novelty.py replays the novelty trigger over it).
"""
from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, NamedTuple

import numpy as np

from ..errors import UserError
from ..hil.loop import HilConfig
from ..perception.visibility import MIN_SNR
from ..provenance import environment
from ..seeding import SeedTree
from .elevation import MapConfig
from .methods import METHODS, BlindMethod, LidarMethod, MethodEvent, Timings, VisionMethod
from .mppi import MPPI, MPPIConfig, WaypointFollower
from .reroute import RerouteDetector, descend, flat_ground, path_along
from .stepask import StepDetector

PRESETS = ("forest", "warehouse", "lot", "dark_lot")
UNFAMILIAR_RAISED = 0.05    # [m] --ask-unfamiliar-raised: a pixel this far above the ground stands up
                            #     (as the occlusion-shadow rule's SHADOW_RAISED)
DEFAULT_WORLD = "lot"
# why the robot asked (ObserveResult.reason), as the episode log says it; "novel" adds the threshold
LOG_REASONS = {"blocked": "blocked: every plan ran into the map's obstacles",
               "unfamiliar": "unfamiliar: something the head was not taught about is near",
               "reroute": "re-routed: asked about the cell that closed the way",
               "step": "a step on the route the map called passable",
               "terrain": "the route ahead crosses ground unlike the ground the robot is on",
               "slip": "the wheels slipped: asked about that ground in an earlier view"}
WORLDS_DIR = Path(__file__).resolve().parents[2] / "worlds"


@dataclass(frozen=True)
class EpisodeConfig:
    method: str = "chungus"             # blind | lidar | chungus | big-chungus
    annotator: str = "oracle"           # terminal | oracle | replay (chungus only)
    alpha: float = 1.0                  # novelty threshold tau = mu + alpha * sigma
    selection: str = "smart"            # random | smart | smart-both | manual
    second_gap: int = HilConfig.second_gap   # chungus: frames looked at from the first image to the second
    seed: int = 0
    renderer: str = "auto"              # auto | egl | tiny
    control_dt: float = 0.1             # [s] 10 Hz
    perception_every: int = 3           # camera + prediction + map fusion every n ticks
    lidar_every: int = 1
    max_speed: float = 0.8              # [m/s] (the paper's runs average ~0.8 m/s)
    max_yaw_rate: float = 1.5           # [rad/s]
    timeout_s: float | None = None      # [s] of driving; None: 60 + 3 * shortest feasible path / max_speed
                                        #     (the ground-truth planner's shortest route, cost-blind; the
                                        #     straight-line route length if the planner finds none)
    stuck_time: float = 20.0            # [s] of driving that ends within `stuck_radius` of where it began
    stuck_radius: float = 1.0           # [m]
    robot_radius: float = 0.35          # [m] footprint used by the map (erosion / inflation);
                                        #     the Jackal's half diagonal is 0.33 m
    map_resolution: float = 0.1         # [m]
    trav_prior: float = 0.5             # traversability of cells the camera never saw
    step_check: bool = False            # optional geometric step check (off: the paper's setup)
    project_at_top: bool = True         # vision: cells are projected into the image at the top of
                                        #     what the depth measured in them (nav/elevation.py)
    max_label_depth: float | None = 6.0  # chungus: HiL pixels only this close (None: any depth)
    min_snr: float = MIN_SNR            # vision methods: pixels whose brightness is under this many
                                        #     of the camera's noise std are neither fused into the map
                                        #     nor asked about - they show nothing (perception/
                                        #     visibility.py; only the dark lot has any); 0: every pixel
    light_weighting: bool = False       # vision methods: a map reading from a dimmer pixel than the
                                        #     cell's best-lit view so far weighs less (nav/elevation.py;
                                        #     only the dark lot has pixels below full light)
    shadow_px: int = MapConfig.shadow_px   # vision methods: pixels this close to a nearer raised
                                        #     surface in the image (the far side of an occluding
                                        #     edge) are not fused (nav/elevation.py); 0: off
    repredict_map: bool = False         # chungus: after each retrain every map cell seen so far takes
                                        #     the new head's value of its fused features (nav/
                                        #     elevation.py feature layer), not only the cells in view
                                        #     (opt-in; embedded / embedded-geo backbones)
    familiarity_gate: bool = True       # vision methods: pixels the head's reconstruction marks as
                                        #     unfamiliar cannot vouch for more than risky ground
    ask_when_blocked: bool = False      # chungus: also stop and ask about the current view when the
                                        #     controller's best plan runs into the map's obstacles
                                        #     (not a paper trigger; off by default: on the preset
                                        #     tasks it did not help, see docs/RESULTS_NAV.md)
    blocked_interval_s: float = 3.0     # [s] of driving between two blocked asks
    ask_unfamiliar: bool = False        # chungus: also stop and ask when a near blob the head was never
                                        #     taught about is in view (hil/selection.unfamiliar_blob;
                                        #     not a paper trigger; opt-in)
    ask_unfamiliar_raised: bool = True  # chungus: also stop and ask when a near blob the head was never
                                        #     taught about stands up from the ground (depth: a rock, a
                                        #     log, a block; not a lit patch of asphalt; not a paper
                                        #     trigger; on by default: seeds 0-14 went from 11/15 to 14/15
                                        #     in the forest, level elsewhere but the night park, see
                                        #     docs/RESULTS_NAV.md; ask_unfamiliar overrides it: every pixel)
    aim_unfamiliar: bool = False        # chungus: a novel ask's intra pair goes on the near blob the head
                                        #     was never taught about, when there is one (hil/loop.py)
    ask_on_reroute: bool = True         # chungus: also stop and ask when a new view made the guide's
                                        #     route much longer, about the cell that closed the way
                                        #     (nav/reroute.py; not a paper trigger; on by default: it
                                        #     took seeds 0-9 from 43/50 to 46/50 on the machine it was
                                        #     measured on; False: the paper's novelty-only trigger)
    reroute_interval_s: float = 10.0    # [s] of driving between two re-route asks
    ask_on_terrain: bool = False        # chungus: also stop and ask when the route ahead crosses ground
                                        #     that looks unlike the ground the robot drives onto and
                                        #     the head calls it ground (hil/terrain.py; not a paper
                                        #     trigger; opt-in)
    ask_on_slip: bool = False           # chungus: also stop and ask about the ground the wheels slip on
                                        #     (achieved under 0.6 of the commanded speed for 0.3 s), in
                                        #     an earlier frame that saw it (nav/slip.py; not a paper
                                        #     trigger)
    ask_on_step: bool = False           # chungus: also stop and ask about a step on the route ahead
                                        #     (the depth sees it) that the map calls passable, when
                                        #     the head cannot vouch for it (nav/stepask.py; not a
                                        #     paper trigger)
    refresh_on_retrain: bool = True     # vision: after a HiL retrain, cells seen again take the new
                                        #     head's prediction outright (no blend with the old head)
    checkpoint: str | None = None       # big-chungus head checkpoint (None: train one, says so)
    backbone: str = "auto"              # chungus, big-chungus: feature backbone (auto: DINOv2 if its weights are
                                        #     present, else embedded-geo: perception/geometry.py)
    label_noise: float = 0.0            # oracle label noise
    replay_file: str | None = None      # replay annotator input
    video: bool = False
    mppi: MPPIConfig | None = None      # None: MPPIConfig() with max_speed / max_yaw_rate
    status: bool = True                 # live status line on stderr
    torch_threads: int | None = 1       # torch intra-op threads during the episode (None: leave);
                                        # 1 is far faster on 2 shared cores (no OpenMP spinning)
    max_labels_images: int | None = None  # optional cap on images asked (None: as the novelty says)
    record_novelty: bool = False        # chungus: write novelty.npz - every frame the learner looked
                                        #     at: tick, time, pose, d_new, tau, asked, why, class token
                                        #     (tools/diag_novelty.py replays the trigger over it)

    def __post_init__(self):
        if self.method not in METHODS:
            raise UserError(f"unknown method {self.method!r}; choose one of {', '.join(METHODS)}")
        if not self.control_dt > 0:
            raise UserError("control_dt must be positive")
        if self.perception_every < 1 or self.lidar_every < 1:
            raise UserError("perception_every and lidar_every must be >= 1")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise UserError(f"--seed must be a non-negative integer, got {self.seed!r}")
        if not self.max_speed > 0:
            raise UserError("max_speed must be positive")
        if not self.min_snr >= 0:
            raise UserError(f"min_snr must be >= 0, got {self.min_snr!r}")
        if not (isinstance(self.shadow_px, int) and self.shadow_px >= 0):
            raise UserError(f"--shadow-px must be a non-negative integer, got {self.shadow_px!r}")
        if self.max_labels_images is not None and not (isinstance(self.max_labels_images, int)
                                                       and self.max_labels_images >= 1):
            raise UserError(f"--max-images must be an integer >= 1, got {self.max_labels_images!r}")
        if self.max_labels_images is not None and self.method != "chungus":
            raise UserError(f"--max-images caps the images CHUNGUS asks; {self.method} asks none")
        if self.repredict_map and self.method != "chungus":
            raise UserError(f"--repredict-map is for --method chungus (its head retrains), not {self.method}")


@dataclass
class EpisodeResult:
    world: str
    task: str
    method: str
    seed: int
    success: bool
    outcome: str                         # success | crash | stuck | timeout | quit
    failure_reason: str | None
    waypoints_reached: int
    waypoints_total: int
    drive_time_s: float                  # sim time spent driving (robot not paused)
    labelling_time_s: float              # charged annotation time
    retrain_time_s: float                # measured head retraining
    elapsed_s: float                     # drive + labelling + retrain (the paper's "time")
    images_annotated: int
    labels: int
    path_length_m: float
    route_length_m: float                # straight-line length through the waypoints
    wall_time_s: float
    pause_wall_s: float                  # wall time spent in labelling pauses
    real_time_factor: float              # drive time / (wall time - pauses)
    ticks: int
    stage_ms_per_tick: dict              # render, perception, mapping, control, physics
    stage_ms_per_call: dict
    label_events: list                   # [{t, x, y, frame, labels, annotation_s, retrain_s, reason}]
    failure_pose: list | None
    trajectory: list                     # [[t, x, y, yaw, v_cmd, w_cmd, v, w], ...]
    alpha: float | None = None
    blocked_asks: int = 0                # chungus: asks triggered by a blocked plan (not novelty)
    unfamiliar_asks: int = 0             # chungus: asks triggered by a near unfamiliar blob
    reroute_asks: int = 0                # chungus: asks about what closed the robot's way
    step_asks: int = 0                   # chungus: asks about a step on the route the map called passable
    terrain_asks: int = 0                # chungus: asks about new terrain on the route ahead
    slip_asks: int = 0                   # chungus: asks about ground the wheels slipped on
    selection: str | None = None
    annotator: str | None = None
    backbone: str | None = None          # vision methods: the feature backbone's name
    shadow_px: int | None = None         # vision methods: MapConfig.shadow_px of the map (0: off)
    notes: list = field(default_factory=list)
    out_dir: str | None = None
    environment: str | None = None       # CPU and library versions (chungus_bullet/provenance.py):
                                         #     episodes are deterministic within one, not across them
    shortest_path_m: float | None = None  # shortest feasible route on the ground truth (sets the timeout)
    timeout_s: float | None = None       # [s] of driving this episode was allowed
    config: dict | None = None           # the EpisodeConfig that ran it (config_record: the fields
                                         #     that can change an episode), so a cached result can be
                                         #     checked against the config asked for (tools/bench_nav.py)

    def summary(self) -> str:
        s = (f"{self.world}/{self.task} {self.method} seed {self.seed}: {self.outcome}"
             f" ({self.waypoints_reached}/{self.waypoints_total} waypoints), drive {self.drive_time_s:.1f} s")
        if self.images_annotated:
            s += (f", {self.images_annotated} images / {self.labels} labels, labelling {self.labelling_time_s:.1f} s,"
                  f" retrain {self.retrain_time_s:.1f} s")
        s += f", path {self.path_length_m:.1f} m, RTF {self.real_time_factor:.2f}"
        if self.failure_reason:
            s += f" [{self.failure_reason}]"
        return s

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=1, default=_json_default) + "\n"


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


# EpisodeConfig fields that cannot change what an episode does (display, threads, recording)
_CONFIG_NOT_OUTCOME = ("status", "torch_threads", "video", "record_novelty")


def config_record(cfg: EpisodeConfig) -> dict:
    """The config fields that can change an episode, as JSON values (EpisodeResult.config)."""
    d = {k: v for k, v in asdict(cfg).items() if k not in _CONFIG_NOT_OUTCOME}
    return json.loads(json.dumps(d, default=_json_default))


def config_mismatch(result: dict, cfg: EpisodeConfig) -> list[str]:
    """What differs between a stored result (its JSON dict) and `cfg`: ["selection: smart, not smart-both", ...].

    Results written before EpisodeResult.config existed are checked on what they recorded
    (method, seed, alpha, selection, shadow_px)."""
    want = config_record(cfg)
    have = result.get("config")
    if have is None:
        have = {"method": result.get("method"), "seed": result.get("seed")}
        if result.get("method") == "chungus":
            have.update(alpha=result.get("alpha"), selection=result.get("selection"))
        if result.get("shadow_px") is not None:
            have["shadow_px"] = result["shadow_px"]
    out = []
    for k, v in want.items():
        if k in have and have[k] != v:
            out.append(f"{k}: {have[k]!r}, not {v!r}")
    return out


# ----------------------------------------------------------------------------- worlds

def resolve_world(world: str | os.PathLike | None):
    """A preset name (forest | warehouse | lot | dark_lot) or a world .json path -> WorldSpec."""
    from ..sim.worldspec import load_world

    if world is None:
        world = DEFAULT_WORLD
    w = str(world)
    if w in PRESETS:
        path = WORLDS_DIR / f"{w}.json"
        if path.exists():
            return load_world(path)
        try:
            from ..sim.generate import generate_world
        except ImportError:
            raise UserError(f"preset world {w!r}: {path} is missing and the generator is not available") from None
        return generate_world(w, 0)
    if not w.endswith(".json") and not Path(w).exists():
        raise UserError(f"unknown world {w!r}: give a preset ({', '.join(PRESETS)}) or a world .json file")
    return load_world(w)


def preset_tasks() -> list[tuple[str, str]]:
    """(world, task) of every preset task, in the paper's order."""
    out = []
    for w in PRESETS:
        spec = resolve_world(w)
        out.extend((w, t.name) for t in spec.tasks)
    return out


# ----------------------------------------------------------------------------- perception

def _build_model(seed: int, backbone: str = "auto"):
    """A fresh model (no labels); backbone "auto": DINOv2 if weights are cached, else embedded-geo."""
    from ..perception.backbone import get_backbone
    from ..perception.head import HIL_HEAD_CONFIG
    from ..perception.model import TraversabilityModel

    return TraversabilityModel(get_backbone(backbone), HIL_HEAD_CONFIG, seed=seed)


def episode_head(run: str | os.PathLike, world=None):
    """(result dict, WorldSpec, model) of an episode folder (`run` / `bench_nav.py` output): the
    session's head retrained from its feature cache - all its labels, the head the robot had at
    the end (retraining is seeded and deterministic). `world`: a WorldSpec, a preset or a world
    .json (default: the preset result.json names; a generated world's file must be given). For
    the diagnosis tools (tools/diag_*.py)."""
    from ..perception.model import FeatureCache

    run = Path(run)
    if not (run / "result.json").is_file() or not (run / "session" / "features.npz").is_file():
        raise UserError(f"{run}: not a CHUNGUS episode folder (needs result.json and session/features.npz)")
    res = json.loads((run / "result.json").read_text())
    spec = world if hasattr(world, "task") else resolve_world(world or res["world"])
    if spec.name != res["world"]:
        raise UserError(f"{run}: the episode ran in world {res['world']!r}, not {spec.name!r}")
    # the episode's own head seed (run_episode), so the retrained head is the robot's, bit for bit
    model = _build_model(SeedTree(int(res.get("seed", 0))).int_seed("perception/head"), res.get("backbone") or "auto")
    model.retrain(FeatureCache.load(run / "session" / "features.npz"))
    return res, spec, model


def default_checkpoint_path(backbone: str = "embedded") -> Path:
    name = "big_chungus.pt" if backbone == "embedded" else f"big_chungus_{backbone}.pt"
    return Path(os.environ.get("CHUNGUS_CACHE", Path.home() / ".cache" / "chungus-bullet")) / name


def shipped_checkpoint_path(backbone: str = "embedded") -> Path:
    """The Big CHUNGUS head shipped with the repository for a backbone (embedded and embedded-geo:
    trained by `train --steps 2000 --lr 0.005` on a 4858-image dataset from fresh seeds; the
    validation HDR is in the README)."""
    return Path(__file__).resolve().parents[2] / "assets" / "big_chungus" / f"big_chungus_{backbone}.pt"


def load_big_chungus(checkpoint: str | None, seed: int, log: Callable[[str], None], backbone: str = "auto"):
    """Load the Big CHUNGUS checkpoint; with none given, the one shipped for the backbone, else
    (or train once and cache) a default trained on a dataset generated from the preset worlds,
    and say so."""
    from ..perception.model import TraversabilityModel

    if checkpoint:
        if not Path(checkpoint).is_file():
            raise UserError(f"--checkpoint {checkpoint}: no such file")
        return TraversabilityModel.load(checkpoint), f"loaded checkpoint {checkpoint}"
    from ..perception.backbone import get_backbone

    bb = get_backbone(backbone)
    shipped = shipped_checkpoint_path(bb.name)
    if shipped.is_file():
        log(f"big-chungus: no --checkpoint given; loading the shipped default {shipped} "
            f"(trained offline on 4858 images, {bb.name} backbone)")
        return (TraversabilityModel.load(shipped, backbone=bb),
                f"no checkpoint given; used the shipped default {shipped}")
    log(f"big-chungus: no shipped checkpoint for the {bb.name!r} backbone")
    path = default_checkpoint_path(bb.name)
    if path.is_file():
        log(f"big-chungus: no --checkpoint given; using the cached default {path}")
        return TraversabilityModel.load(path), f"no checkpoint given; used cached default {path}"
    log(f"big-chungus: no --checkpoint given; generating a dataset from the preset worlds and "
        f"training one (cached at {path})")
    from .big_chungus import train_big_chungus

    train_big_chungus(path, seed=0, log=log, backbone=bb.name)
    return TraversabilityModel.load(path), f"no checkpoint given; trained a default on a generated dataset ({path})"


def _backbone_name(method) -> str | None:
    pred = getattr(method, "predictor", None)
    model = getattr(pred, "model", None) or getattr(getattr(pred, "learner", None), "model", None)
    return getattr(getattr(model, "backbone", None), "name", None)


class ModelPredictor:
    """Big CHUNGUS: a fixed head, no labels asked."""

    def __init__(self, model, familiarity_gate: bool = True):
        self.model = model
        self.gate = familiarity_gate

    def __call__(self, frame, tick, visible=None):
        return self.model.navigation_traversability(self.model.predict(frame.rgb), self.gate), None


def project_point(xyz, frame, tolerance: float = 0.3) -> tuple[float, float] | None:
    """Pixel (x, y) of world point `xyz` in a CameraFrame (K, T_world_cam, depth), or None when it
    is behind the camera, outside the image or hidden (the depth there is `tolerance` + 5% nearer)."""
    T = np.asarray(frame.T_world_cam, float)
    p = T[:3, :3].T @ (np.asarray(xyz, float) - T[:3, 3])
    if p[2] <= 0.2:
        return None
    K = np.asarray(frame.K, float)
    u, v = K[0, 0] * p[0] / p[2] + K[0, 2], K[1, 1] * p[1] / p[2] + K[1, 2]
    h, w = np.asarray(frame.depth).shape
    ui, vi = int(round(u)), int(round(v))
    if not (0 <= ui < w and 0 <= vi < h):
        return None
    if float(frame.depth[vi, ui]) < p[2] - tolerance - 0.05 * p[2]:
        return None
    return float(u), float(v)


class HilPredictor:
    """CHUNGUS: the HiL learner decides per frame whether to stop and ask."""

    def __init__(self, learner, max_images: int | None = None, familiarity_gate: bool = True):
        self.learner = learner
        self.max_images = max_images
        self.gate = familiarity_gate
        self.last_result = None
        self.pending: str | None = None     # "blocked" / "reroute" / "step": ask about the next frame
                                            #     whatever its novelty
        self.pending_target = None          # "reroute" / "step": world (x, y, z) of the cell to ask about;
                                            #     "slip": (slip point, gripping point or None)
        self.pending_until = 0              # ... asked about in the first frame that shows it, up to this tick
        self.waiting = None                 # (reason, cell) not yet in view (does not force a frame per tick)
        self.route_fn = None                # terrain trigger: () -> (N, 2) world points of the route ahead
        self.ground = 0.0                   # ... projected at this height [m]
        self.terrain_asked: list = []       # world (x, y) of the terrain asks so far (never again within
        self.terrain_avoid = 2.0            #     this many metres)
        self.recent = None                  # slip trigger: deque of the last (tick, frame)s (nav/slip.py)
        self.frames = None                  # record_novelty: a NoveltyRow per frame looked at
        self.at = None                      # ... (t, x, y, yaw) of this tick, set by the runner
        self.last_coefficients = None       # repredict: the last prediction's per-pixel coefficients

    def enable_coefficients(self) -> int:
        """Make every prediction keep its factored coefficients (the map's feature layer with
        `repredict`, VisionMethod); returns their channels (0: the backbone is not factored)."""
        basis = getattr(self.learner.model.backbone, "basis", None)
        if basis is None:
            return 0
        self.learner.model.keep_coefficients = True
        return int(basis.shape[1])

    def navigate_coefficients(self, coef):
        """(N, d) fused features -> (N,) the current head's navigation value (the map's repredict)."""
        return self.learner.model.navigation_from_coefficients(coef, self.gate)

    def _observe(self, tick: int, frame, **kw):
        """learner.observe_frame, and with record_novelty its NoveltyRow (`known`: the session had
        labelled this frame already - a resumed run sees it again and never asks it)."""
        from ..hil.loop import image_id_for
        known = self.frames is not None and image_id_for(tick) in self.learner.known
        res = self.learner.observe_frame(tick, frame, **kw)
        self.last_result = res
        if self.frames is not None:
            self.frames.append(NoveltyRow.of(tick, self.at, res, known))
        return res

    def _route(self, frame):
        """((N, 2) pixels, (N,) metres along) of the route ahead in `frame` (NaN where a point is
        out of view or hidden), less the points near an earlier terrain ask; None without a route."""
        pts = self.route_fn() if self.route_fn is not None else None
        if pts is None or len(pts) < 2:
            return None
        along = path_along(pts)
        pix = np.full((len(pts), 2), np.nan)
        for k, (x, y) in enumerate(pts):
            if any(math.hypot(x - ax, y - ay) < self.terrain_avoid for ax, ay in self.terrain_asked):
                continue
            uv = project_point((x, y, self.ground), frame)
            if uv is not None:
                pix[k] = uv
        return pix, along, pts

    @property
    def needs_frame(self) -> bool:
        """Render a frame on the next tick, off the perception cadence: only for a blocked ask. A
        re-route ask waits for the next regular frame (forcing one changed the trajectory of
        episodes in which nothing was then asked)."""
        return self.pending == "blocked"

    def _slip_frame(self, target, reference=None):
        """(tick, frame, pixels) of the most recent kept frame, not labelled yet, that saw the world
        point `target` (x, y, z) from at least SEEN_FROM m away: pixels (x, y, xr, yr) with the
        `reference` point's pixel too, from the newest such frame that shows both MIN_SEPARATION
        px apart, else (x, y) from the newest that shows the target; None if none did."""
        from ..hil.loop import image_id_for
        from ..hil.terrain import MIN_SEPARATION
        from .slip import SEEN_FROM
        alone = None
        for tick, frame in reversed(self.recent or ()):
            if image_id_for(int(tick)) in self.learner.known:
                continue
            cam = np.asarray(frame.T_world_cam, float)[:2, 3]
            if math.hypot(target[0] - cam[0], target[1] - cam[1]) < SEEN_FROM:
                continue
            uv = project_point(target, frame)
            if uv is None:
                continue
            ref = project_point(reference, frame) if reference is not None else None
            if ref is not None and math.hypot(uv[0] - ref[0], uv[1] - ref[1]) >= MIN_SEPARATION:
                return tick, frame, (*uv, *ref)
            alone = alone or (tick, frame, uv)
        return alone

    def _ask_slip(self, frame, tick, target):
        """The slip ask (nav/slip.py): ask about the past frame that saw the ground under the robot
        (`target`: (slip point, gripping point or None), world (x, y, z)), then the current frame's
        map values from the retrained head (nothing else is asked now)."""
        past = self._slip_frame(*target) if target is not None else None
        if past is None:
            return None
        res = self._observe(int(past[0]), past[1], force="slip", target=past[2])     # an older frame
        if not res.asked:
            return None
        pred = self.learner.predict(frame.rgb)
        trav = self.learner.model.navigation_traversability(pred, self.gate)
        return trav, MethodEvent(res.frame_id, len(res.labels), res.annotation_s, res.annotation_wall_s,
                                 res.retrain_s, quit=res.quit, reason=res.reason)

    def __call__(self, frame, tick, visible=None):
        force, self.pending = self.pending, None
        target, self.pending_target = self.pending_target, None
        if self.recent is not None:
            self.recent.append((int(tick), frame))
        if self.max_images is not None and len(self.learner.known) >= self.max_images:
            pred = self.learner.model.predict(frame.rgb)
            self.last_coefficients = pred.coefficients
            return self.learner.model.navigation_traversability(pred, self.gate), None
        if force == "slip":
            out = self._ask_slip(frame, tick, target)
            if out is not None:
                return out
            force = None                    # nothing kept saw it: this frame goes on as usual
        pixel = None
        if force is None and self.waiting is not None and tick < self.pending_until:
            force, target = self.waiting                     # still looking for the cell
        self.waiting = None
        if force in ("reroute", "step"):
            pixel = project_point(target, frame) if target is not None else None
            if pixel is None:
                if target is not None and tick < self.pending_until:    # the cell is out of this view:
                    self.waiting = (force, target)                        # look again in the next frames
                force = None                                              # (at the normal perception rate)
        route = self._route(frame) if self.route_fn is not None and force is None else None
        extra = {} if route is None else {"route": route[:2]}
        res = self._observe(int(tick), frame, force=force, visible=visible, target=pixel, **extra)
        if res.asked and res.reason == "terrain" and res.route_index is not None:
            self.terrain_asked.append(tuple(float(v) for v in route[2][res.route_index]))
        trav = self.learner.model.navigation_traversability(res.prediction, self.gate)
        self.last_coefficients = getattr(res.prediction, "coefficients", None)
        if not res.asked:
            return trav, None
        return trav, MethodEvent(res.frame_id, len(res.labels), res.annotation_s, res.annotation_wall_s,
                                 res.retrain_s, quit=res.quit, reason=res.reason)


# ----------------------------------------------------------------------------- the runner

class _Status:
    """One live status line on a terminal (carriage return), a plain line every 10 s otherwise."""

    def __init__(self, enabled: bool, stream=None):
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = enabled and hasattr(self.stream, "isatty") and self.stream.isatty()
        self._last_wall = 0.0
        self._last_sim = -1e9
        self._width = 0

    def update(self, text: str, sim_t: float) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if self.tty:
            if now - self._last_wall < 0.25:
                return
            self._last_wall = now
            pad = max(0, self._width - len(text))
            self.stream.write("\r" + text + " " * pad)
            self.stream.flush()
            self._width = len(text)
        elif sim_t - self._last_sim >= 10.0:
            self._last_sim = sim_t
            self.stream.write(text + "\n")
            self.stream.flush()

    def message(self, text: str) -> None:
        if not self.enabled:
            return
        if self.tty and self._width:
            self.stream.write("\r" + " " * self._width + "\r")
            self._width = 0
        self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty and self._width:
            self.stream.write("\n")
            self.stream.flush()


def make_method(cfg: EpisodeConfig, spec, out_dir: Path | None, log, resume: str | None = None,
                on_pause=None, annotator=None):
    """The method object for `cfg.method` (plus notes and the HiL learner, if any)."""
    notes = []
    bounds = spec.bounds
    if cfg.method == "blind":
        return BlindMethod(bounds, cfg.map_resolution), notes, None
    if cfg.method == "lidar":
        return LidarMethod(bounds, cfg.map_resolution, cfg.robot_radius, cfg.lidar_every), notes, None
    # what every camera map takes from the config (only the predictor differs between them)
    vision = dict(step_check=cfg.step_check, project_at_top=cfg.project_at_top, min_snr=cfg.min_snr,
                  light_weighting=cfg.light_weighting, shadow_px=cfg.shadow_px)
    if cfg.method == "gt-vision":
        m = VisionMethod("gt-vision", lambda frame, tick, visible=None: (frame.traversability, None), bounds, cfg.map_resolution,
                         cfg.robot_radius, cfg.perception_every, cfg.trav_prior, **vision)
        return m, ["gt-vision: ground-truth pixels instead of a prediction (diagnostic upper bound)"], None
    if cfg.method == "big-chungus":
        model, note = load_big_chungus(cfg.checkpoint, cfg.seed, log, cfg.backbone)
        notes.append(note)
        m = VisionMethod("big-chungus", ModelPredictor(model, cfg.familiarity_gate), bounds, cfg.map_resolution, cfg.robot_radius,
                         cfg.perception_every, cfg.trav_prior, **vision)
        return m, notes, None
    # chungus: HiL from no labels
    from ..hil.annotators import make_annotator
    from ..hil.loop import HilConfig, HilLearner
    from ..hil.session import SessionStore

    seeds = SeedTree(cfg.seed)
    model = _build_model(seeds.int_seed("perception/head"), cfg.backbone)
    if annotator is None:
        annotator = make_annotator(cfg.annotator, label_noise=cfg.label_noise, seed=seeds.int_seed("annotator"),
                                   replay_file=cfg.replay_file)
    store = None
    if resume:
        store = SessionStore.open(resume)
    elif out_dir is not None:
        store = SessionStore.create(out_dir / "session", {
            "source": "run", "world": spec.name, "method": cfg.method, "seed": cfg.seed, "alpha": cfg.alpha,
            "selection": cfg.selection, "annotator": cfg.annotator, "backbone": model.backbone.name})
    learner = HilLearner(model, annotator, HilConfig(alpha=cfg.alpha, selection=cfg.selection,
                                                     max_label_depth=cfg.max_label_depth,
                                                     min_snr=cfg.min_snr,
                                                     ask_unfamiliar=cfg.ask_unfamiliar or cfg.ask_unfamiliar_raised,
                                                     unfamiliar_raised=(UNFAMILIAR_RAISED if cfg.ask_unfamiliar_raised
                                                                        and not cfg.ask_unfamiliar else None),
                                                     aim_unfamiliar=cfg.aim_unfamiliar,
                                                     ask_terrain=cfg.ask_on_terrain,
                                                     second_gap=cfg.second_gap,
                                                     seed=seeds.int_seed("hil")),
                         store=store, on_pause=on_pause, log=None)   # the runner logs each pause
    if resume:
        n = learner.restore()
        notes.append(f"resumed session {resume} with {n} labelled images")
        log(f"resumed {resume}: {n} labelled images, {len(learner.labels)} labels")
    m = VisionMethod("chungus", HilPredictor(learner, cfg.max_labels_images, cfg.familiarity_gate), bounds, cfg.map_resolution,
                     cfg.robot_radius, cfg.perception_every, cfg.trav_prior, refresh_on_retrain=cfg.refresh_on_retrain,
                     repredict=cfg.repredict_map, **vision)
    return m, notes, learner


def shortest_feasible_length(spec, task) -> float | None:
    """Length [m] of the shortest route through the task's waypoints on the ground truth (the
    planner's grid: solid objects inflated by its robot radius, impassable ground blocked; cost-blind,
    so the length, not the preferred ground, counts); None if there is none."""
    from ..sim import planner

    path = planner.plan_route(planner.plan_grid(spec), task.route(), cost_weight=0.0)
    return None if path is None else planner.path_length(path)


def run_episode(spec, config: EpisodeConfig = EpisodeConfig(), task: str | None = None,
                out: str | os.PathLike | None = None, resume: str | None = None,
                annotator=None, sim_factory=None) -> EpisodeResult:
    """Run one episode; writes the output folder when `out` is given."""
    from ..sim.simulator import SimConfig, Simulator

    cfg = config
    tsk = spec.task(task)
    out_dir = Path(out) if out is not None else None
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
    status = _Status(cfg.status)
    log = status.message

    seeds = SeedTree(cfg.seed)
    threads_before = None
    if cfg.torch_threads is not None:
        import torch

        threads_before = torch.get_num_threads()
        torch.set_num_threads(int(cfg.torch_threads))
    if sim_factory is None:
        sim = Simulator(spec, SimConfig(renderer=cfg.renderer, max_speed=cfg.max_speed,
                                        max_yaw_rate=max(cfg.max_yaw_rate, 0.1)),
                        seed=seeds.int_seed("sim"))
    else:
        sim = sim_factory(spec, cfg)
    wall0 = time.perf_counter()
    try:
        state = sim.reset(tsk.start)
        mcfg = cfg.mppi or MPPIConfig(v_max=cfg.max_speed, w_max=cfg.max_yaw_rate, dt=cfg.control_dt,
                                      seed=seeds.int_seed("mppi"))
        ctrl = MPPI(mcfg)
        follower = WaypointFollower(np.array(tsk.waypoints), tsk.reach_tolerance)
        timings = Timings()
        traj: list[list[float]] = []
        label_events: list[dict] = []
        pause_wall = 0.0
        labelling = 0.0
        retrain = 0.0
        brake_ticks = [0]
        crash_info: dict = {}
        last_blocked = -math.inf
        last_reroute = -math.inf

        def record(st, cmd):
            p = st.pose
            traj.append([round(float(st.t), 3), float(p[0]), float(p[1]), float(p[2]), float(cmd[0]),
                         float(cmd[1]), float(st.vel[0]), float(st.vel[1])])

        def physics(v, w):
            t0 = time.perf_counter()
            st = sim.step(v, w, cfg.control_dt)
            timings.add("physics", time.perf_counter() - t0)
            record(st, (v, w))
            if st.crashed and not crash_info:
                crash_info["with"] = st.crash_with
            return st

        holder = {"state": state}

        def on_pause(image):
            """The learner is about to ask: command zero twist until the robot stands still."""
            st = holder["state"]
            for _ in range(10):
                if abs(float(st.vel[0])) < 0.05 and abs(float(st.vel[1])) < 0.1:
                    break
                st = physics(0.0, 0.0)
                brake_ticks[0] += 1
            holder["state"] = st

        method, notes, learner = make_method(cfg, spec, out_dir, log, resume=resume, on_pause=on_pause,
                                             annotator=annotator)
        # a resumed session counts on from what it had (status line, image numbers)
        n_images, n_labels = (len(learner.known), len(learner.labels)) if learner is not None else (0, 0)
        if cfg.method == "chungus" and cfg.annotator == "terminal":
            status.enabled = status.enabled  # status keeps running between labelling pauses
        video = _Video(out_dir / "episode.mp4", fps=1.0 / (cfg.control_dt * cfg.perception_every)) \
            if (cfg.video and out_dir is not None) else None

        route = tsk.route()
        route_len = tsk.length()
        shortest = shortest_feasible_length(spec, tsk)
        timeout = (cfg.timeout_s if cfg.timeout_s is not None
                   else 60.0 + 3.0 * (shortest if shortest is not None else route_len) / cfg.max_speed)
        t_start = float(state.t)
        stuck_since = None
        outcome, reason = None, None
        record(state, (0.0, 0.0))
        tick = 0
        wall0 = time.perf_counter()          # the real-time factor counts from the first tick
        follower.update(state.pose[:2], state.t)
        reroute = (RerouteDetector(radius=cfg.robot_radius, lethal=mcfg.lethal_threshold, risky=mcfg.trav_threshold)
                   if learner is not None and cfg.ask_on_reroute else None)
        steps = (StepDetector(radius=cfg.robot_radius, passable=mcfg.lethal_threshold)
                 if learner is not None and cfg.ask_on_step else None)
        slips = None
        if learner is not None and cfg.ask_on_slip:
            from collections import deque

            from .slip import RECENT, SlipDetector
            slips = SlipDetector()
            method.predictor.recent = deque(maxlen=RECENT)
        if learner is not None and cfg.ask_on_terrain:
            from ..hil.terrain import AHEAD
            method.predictor.ground = method.map.config.ground_height
            method.predictor.route_fn = lambda: (None if ctrl.guide is None
                                                 else descend(*ctrl.guide, holder["state"].pose[:2], AHEAD[1]))
        recording = cfg.record_novelty and learner is not None
        if recording:
            method.predictor.frames = []
            prior_tokens = learner.index.vectors()      # a resumed session's images
        while outcome is None:
            holder["state"] = state
            if recording:
                method.predictor.at = (float(state.t) - t_start, *(float(v) for v in state.pose))
            event = method.update(sim, state, tick, timings)
            state = holder["state"]                       # braking steps during a pause
            if event is not None:
                pause_wall += event.annotation_wall_s + event.retrain_s
                labelling += event.annotation_s
                retrain += event.retrain_s
                n_images += 1 if event.n_labels else 0
                n_labels += event.n_labels
                label_events.append({"t": float(state.t), "x": float(state.pose[0]), "y": float(state.pose[1]),
                                     "frame": event.frame_id, "labels": event.n_labels,
                                     "annotation_s": event.annotation_s, "retrain_s": event.retrain_s,
                                     "reason": event.reason})
                if event.quit:
                    log(f"  t={state.t - t_start:6.1f} s  quit while labelling frame {event.frame_id} "
                        f"({event.n_labels} of its labels confirmed; every confirmed label is saved)")
                    outcome, reason = "quit", "the annotator quit"
                    break
                thr = getattr(getattr(method.predictor, "last_result", None), "threshold", float("nan"))
                why = LOG_REASONS.get(event.reason, f"novel, threshold was {thr:.3g}")
                log(f"  t={state.t - t_start:6.1f} s  labelled image {n_images} (frame {event.frame_id}): "
                    f"{event.n_labels} label(s), annotation {event.annotation_s:.1f} s, retrain "
                    f"{event.retrain_s:.2f} s ({why})")
            if crash_info:
                outcome, reason = "crash", f"collision with {crash_info.get('with') or 'an obstacle'}"
                break
            trav, origin, res = method.bev()
            t0 = time.perf_counter()
            v, w = ctrl.solve(state.pose, follower.current, trav, origin, res, method.traction())
            timings.add("control", time.perf_counter() - t0)
            if (learner is not None and cfg.ask_when_blocked and ctrl.info.blocked
                    and float(state.t) - t_start - last_blocked >= cfg.blocked_interval_s):
                # the best plan runs into an obstacle: stop, and ask about the next frame
                method.predictor.pending = "blocked"
                last_blocked = float(state.t) - t_start
                v, w = 0.0, 0.0
            if reroute is not None:
                mp = method.map
                # a pending step ask (which the learner may decline) does not hold a re-route ask
                # back: it is overridden, so an episode whose step trigger asks nothing is the
                # episode without it
                waiting = method.predictor.waiting
                can_ask = (method.predictor.pending in (None, "step") and (waiting is None or waiting[0] == "step")
                           and float(state.t) - t_start - last_reroute >= cfg.reroute_interval_s)
                culprit = reroute.update(float(state.t) - t_start, ctrl.guide, ctrl.guide_goal, state.pose[:2], trav,
                                         method.traction(), origin, res,
                                         lambda: flat_ground(mp.elevation, mp.known_mask(), mp.config.ground_height),
                                         can_ask=can_ask)
                if culprit is not None:
                    # new views closed the way: ask about the cell that did it, in the first frame
                    # of the next few seconds that shows it
                    z = method.map.height_at(culprit)
                    method.predictor.pending = "reroute"
                    method.predictor.pending_target = (float(culprit[0]), float(culprit[1]), z)
                    method.predictor.pending_until = tick + int(round(5.0 / cfg.control_dt))
                    method.predictor.waiting = None
                    last_reroute = float(state.t) - t_start
            if steps is not None and method.predictor.pending is None and method.predictor.waiting is None:
                mp = method.map
                step = steps.update(ctrl.guide, state.pose[:2], method.traction(), mp.elevation, mp.known_mask,
                                    origin, res, mp.config.ground_height)
                if step is not None:
                    # the depth sees a step on the route that the map would drive over: ask about
                    # it in the first frame of the next 2 s that shows it, if the head cannot vouch
                    method.predictor.pending = "step"
                    method.predictor.pending_target = (float(step[0]), float(step[1]), method.map.height_at(step))
                    method.predictor.pending_until = tick + int(round(2.0 / cfg.control_dt))
            if slips is not None and slips.update(float(state.t), state.pose[:2], traj[-1][4], traj[-1][6],
                                                  can_ask=method.predictor.pending is None
                                                  and method.predictor.waiting is None):
                # the wheels are slipping: ask, in the next frame, about an earlier view of this ground
                z = method.map.config.ground_height
                ref = slips.reference
                method.predictor.pending = "slip"
                method.predictor.pending_target = ((float(state.pose[0]), float(state.pose[1]), z),
                                                   None if ref is None else (ref[0], ref[1], z))
            if video is not None and method.last_frame is not None and tick % cfg.perception_every == 0:
                video.add(method, state, follower, ctrl)
            state = physics(v, w)
            tick += 1
            drive_t = float(state.t) - t_start
            if follower.update(state.pose[:2], state.t):
                sim.step(0.0, 0.0, cfg.control_dt)
                outcome = "success"
                break
            if crash_info or state.crashed:
                outcome, reason = "crash", f"collision with {state.crash_with or crash_info.get('with') or 'an obstacle'}"
                break
            # stuck: every pose of the last stuck_time seconds within stuck_radius of the current one
            # (a detour that moves away from the goal is not "stuck"; oscillating in place is)
            if float(state.t) - t_start >= cfg.stuck_time and tick % 5 == 0:
                here = np.asarray(state.pose[:2], float)
                window = np.array([r[1:3] for r in traj[-int(cfg.stuck_time / cfg.control_dt) - 1 :]])
                if np.hypot(*(window - here).T).max() < cfg.stuck_radius:
                    outcome, reason = "stuck", (f"moved less than {cfg.stuck_radius:g} m in {cfg.stuck_time:.0f} s "
                                                f"on {state.terrain}")
                    break
            if getattr(state, "stuck", False):
                stuck_since = stuck_since if stuck_since is not None else float(state.t)
                if float(state.t) - stuck_since > cfg.stuck_time / 4:
                    outcome, reason = "stuck", f"stuck on {state.terrain}"
                    break
            else:
                stuck_since = None
            if drive_t > timeout:
                outcome, reason = "timeout", f"timeout after {timeout:.0f} s"
                break
            dist = follower.distance(state.pose[:2])
            wall = time.perf_counter() - wall0 - pause_wall
            rtf = drive_t / wall if wall > 0 else 0.0
            status.update(f"[{cfg.method}] t={drive_t:6.1f} s  v={float(state.vel[0]):4.2f} m/s  "
                          f"wp {follower.index + 1}/{len(follower.waypoints)} {dist:5.1f} m  "
                          f"labels {n_labels} ({n_images} img)  RTF {rtf:4.2f}", drive_t)
        status.close()
        wall_total = time.perf_counter() - wall0
        drive_t = float(state.t) - t_start
        if learner is not None:
            tot = learner.totals()
            n_images, n_labels = tot["images_labelled"], tot["labels"]
        path = np.array([[r[1], r[2]] for r in traj])
        path_len = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if len(path) > 1 else 0.0
        ticks = max(tick, 1)
        stages = ("render", "perception", "mapping", "control", "physics")
        per_tick = {s: round(1e3 * getattr(timings, s) / ticks, 3) for s in stages}
        per_tick["total"] = round(sum(per_tick[s] for s in stages), 3)
        per_call = {s: round(1e3 * getattr(timings, s) / max(timings.calls[s], 1), 3) for s in stages}
        driving_wall = wall_total - pause_wall
        result = EpisodeResult(
            world=spec.name, task=tsk.name, method=cfg.method, seed=cfg.seed,
            success=outcome == "success", outcome=outcome, failure_reason=reason,
            waypoints_reached=follower.index, waypoints_total=len(follower.waypoints),
            drive_time_s=round(drive_t, 3), labelling_time_s=round(labelling, 3), retrain_time_s=round(retrain, 3),
            elapsed_s=round(drive_t + labelling + retrain, 3), images_annotated=n_images, labels=n_labels,
            path_length_m=round(path_len, 3), route_length_m=round(route_len, 3),
            shortest_path_m=None if shortest is None else round(shortest, 3), timeout_s=round(timeout, 3),
            wall_time_s=round(wall_total, 3), pause_wall_s=round(pause_wall, 3),
            real_time_factor=round(drive_t / driving_wall, 3) if driving_wall > 0 else 0.0,
            ticks=tick, stage_ms_per_tick=per_tick, stage_ms_per_call=per_call,
            label_events=label_events,
            blocked_asks=sum(1 for e in label_events if e["reason"] == "blocked" and e["labels"]),
            unfamiliar_asks=sum(1 for e in label_events if e["reason"] == "unfamiliar" and e["labels"]),
            reroute_asks=sum(1 for e in label_events if e["reason"] == "reroute" and e["labels"]),
            step_asks=sum(1 for e in label_events if e["reason"] == "step" and e["labels"]),
            terrain_asks=sum(1 for e in label_events if e["reason"] == "terrain" and e["labels"]),
            slip_asks=sum(1 for e in label_events if e["reason"] == "slip" and e["labels"]),
            failure_pose=None if outcome == "success" else [float(v) for v in state.pose],
            trajectory=traj,
            alpha=cfg.alpha if cfg.method == "chungus" else None,
            selection=cfg.selection if cfg.method == "chungus" else None,
            annotator=cfg.annotator if cfg.method == "chungus" else None,
            backbone=_backbone_name(method),
            shadow_px=method.map.config.shadow_px if isinstance(method, VisionMethod) else None,
            notes=notes, out_dir=str(out_dir) if out_dir is not None else None, environment=environment(),
            config=config_record(cfg))
        if video is not None:
            video.close()
        if out_dir is not None:
            tmp = out_dir / "result.json.tmp"
            tmp.write_text(result.to_json())
            os.replace(tmp, out_dir / "result.json")
            write_trajectory_png(out_dir / "trajectory.png", method, spec, tsk, result)
            if recording:
                write_novelty_record(out_dir / "novelty.npz", method.predictor.frames, learner.config.alpha,
                                     prior_tokens, learner.config.second_gap)
        if learner is not None and learner.store is not None:
            learner.store.close()
        return result
    finally:
        sim.close()
        if threads_before is not None:
            import torch

            torch.set_num_threads(threads_before)


class NoveltyRow(NamedTuple):
    """What novelty.npz keeps of one frame the learner looked at (not the prediction's images)."""
    tick: int                    # the frame's id (a slip ask's frame is an older one)
    t: float                     # episode driving time [s] when the learner looked at it
    pose: tuple                  # ... and the robot's (x, y, yaw)
    d_new: float
    tau: float                   # inf: fewer than two images
    asked: bool
    reason: str                  # "" when not asked; "novel" or another trigger's name
    known: bool                  # labelled already (a resumed run sees its session's frames again)
    token: np.ndarray | None     # the class token the novelty check used

    @classmethod
    def of(cls, tick: int, at, res, known: bool) -> "NoveltyRow":
        token = None if res.prediction is None else np.asarray(res.prediction.class_token, np.float32).copy()
        return cls(tick, at[0], tuple(at[1:]), float(res.distance), float(res.threshold), bool(res.asked),
                   (res.reason or "") if res.asked else "", bool(known), token)


def write_novelty_record(path: Path, rows: list[NoveltyRow], alpha: float, prior=None, second_gap: int = 1) -> Path:
    """novelty.npz (record_novelty): the NoveltyRow fields as arrays, one row per frame the HiL
    learner looked at, in order; alpha and second_gap (HilConfig); prior: the tokens the index held
    before the first frame (a resumed session's images). `perception.novelty.replay` re-runs the trigger over it
    (tools/diag_novelty.py)."""
    n = len(rows)
    dim = next((len(r.token) for r in rows if r.token is not None), 0)
    tokens = np.zeros((n, dim), np.float32)
    for i, r in enumerate(rows):
        if r.token is not None:
            tokens[i] = r.token
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez_compressed(tmp, tick=np.array([r.tick for r in rows], np.int64),
                        t=np.array([r.t for r in rows], np.float64),
                        pose=np.array([r.pose for r in rows], np.float64).reshape(n, 3),
                        d_new=np.array([r.d_new for r in rows], np.float64),
                        tau=np.array([r.tau for r in rows], np.float64),
                        asked=np.array([r.asked for r in rows], bool),
                        known=np.array([r.known for r in rows], bool),
                        reason=np.array([r.reason for r in rows], dtype="U12"),
                        token=tokens, alpha=np.float64(alpha), second_gap=np.int64(second_gap),
                        prior=np.zeros((0, dim), np.float32) if prior is None else np.asarray(prior, np.float32))
    os.replace(tmp, path)
    return path


# ----------------------------------------------------------------------------- pictures

def _colour_map(trav: np.ndarray, known: np.ndarray | None) -> np.ndarray:
    """Traversability (H, W) -> BGR image, red 0 -> yellow -> green 1, unknown darkened; y up."""
    t = np.clip(trav, 0, 1)
    b = np.zeros_like(t)
    g = np.clip(2 * t, 0, 1)
    r = np.clip(2 * (1 - t), 0, 1)
    img = (np.stack([b, g, r], -1) * 255).astype(np.uint8)
    if known is not None:
        img[~known] = (img[~known] * 0.35 + 40).astype(np.uint8)
    return img[::-1].copy()


def write_trajectory_png(path: Path, method, spec, task, result: EpisodeResult) -> Path:
    import cv2

    trav, origin, res = method.bev()
    known = method.known() if hasattr(method, "known") else None
    H, W = trav.shape
    scale = max(1, int(math.ceil(900 / max(H, W))))
    panels = []
    gt = ground_truth_on(spec, origin, res, (H, W))
    for m, k in ((trav, known), gt or (None, None)):
        if m is None:
            continue
        panels.append(cv2.resize(_colour_map(m, k), (W * scale, H * scale), interpolation=cv2.INTER_NEAREST))

    def px(x, y):
        return (int(round((x - origin[0]) / res * scale)), int(round((H - (y - origin[1]) / res) * scale)))

    for i, img in enumerate(panels):
        _draw_run(img, px, task, result, res, scale, "method map" if i == 0 else "ground truth")
    img = np.concatenate(panels, axis=1) if len(panels) > 1 else panels[0]
    cv2.imwrite(str(path), img)
    return path


def ground_truth_on(spec, origin, res: float, shape):
    """(traversability, inside-the-world mask) of the ground truth (terrain; solid objects = 0)
    sampled on a map grid, or None without the planner."""
    try:
        from ..sim.planner import plan_grid
    except ImportError:
        return None
    g = plan_grid(spec, resolution=res)
    gt = np.where(g.solid, 0.0, g.traversability).astype(np.float32)
    H, W = shape
    xs = origin[0] + (np.arange(W) + 0.5) * res
    ys = origin[1] + (np.arange(H) + 0.5) * res
    j = np.floor((xs - g.xmin) / g.resolution).astype(int)
    i = np.floor((ys - g.ymin) / g.resolution).astype(int)
    inside = (i[:, None] >= 0) & (i[:, None] < gt.shape[0]) & (j[None, :] >= 0) & (j[None, :] < gt.shape[1])
    out = gt[np.clip(i, 0, gt.shape[0] - 1)[:, None], np.clip(j, 0, gt.shape[1] - 1)[None, :]]
    return np.where(inside, out, 0.5).astype(np.float32), inside


def _draw_run(img, px, task, result: EpisodeResult, res: float, scale: int, title: str) -> None:
    import cv2

    pts = np.array([px(r[1], r[2]) for r in result.trajectory], np.int32)
    if len(pts) > 1:
        cv2.polylines(img, [pts.reshape(-1, 1, 2)], False, (255, 120, 0), 2, cv2.LINE_AA)
    sx, sy = task.start[:2]
    cv2.circle(img, px(sx, sy), 6, (255, 255, 255), 2, cv2.LINE_AA)
    for i, (wx, wy) in enumerate(task.waypoints):
        col = (255, 0, 255)
        cv2.circle(img, px(wx, wy), max(3, int(task.reach_tolerance / res * scale)), col, 2, cv2.LINE_AA)
        cv2.putText(img, str(i + 1), px(wx + 0.6, wy + 0.6), cv2.FONT_HERSHEY_SIMPLEX, 0.6, col, 2, cv2.LINE_AA)
    for ev in result.label_events:
        cv2.drawMarker(img, px(ev["x"], ev["y"]), (0, 255, 255), cv2.MARKER_DIAMOND, 12, 2)
    if result.failure_pose is not None and not result.success:
        cv2.drawMarker(img, px(*result.failure_pose[:2]), (0, 0, 255), cv2.MARKER_TILTED_CROSS, 22, 3)
    text = f"{title}: {result.world}/{result.task} {result.method} seed {result.seed}: {result.outcome}"
    if result.images_annotated:
        text += f", {result.images_annotated} images"
    if result.failure_reason:
        text += f" ({result.failure_reason})"
    cv2.rectangle(img, (0, 0), (img.shape[1], 34), (30, 30, 30), -1)
    cv2.putText(img, text, (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)


class _Video:
    """camera | prediction | map around the robot, 240 px high, mp4v."""

    def __init__(self, path: Path, fps: float):
        self.path = path
        self.fps = fps
        self.writer = None

    def add(self, method, state, follower, ctrl) -> None:
        import cv2

        frame = method.last_frame
        rgb = np.asarray(frame.rgb)
        h, w = rgb.shape[:2]
        cam = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
        pred = method.last_prediction
        pred_img = _colour_map(np.asarray(pred), None)[::-1] if pred is not None else np.zeros_like(cam)
        pred_img = cv2.resize(pred_img, (w, h))
        trav, origin, res = method.bev()
        known = method.known() if hasattr(method, "known") else None
        half = int(6.0 / res)
        ci = int((state.pose[1] - origin[1]) / res)
        cj = int((state.pose[0] - origin[0]) / res)
        pad = np.pad(_colour_map(trav, known)[::-1], ((half, half), (half, half), (0, 0)))
        crop = pad[ci : ci + 2 * half, cj : cj + 2 * half][::-1]
        crop = cv2.resize(np.ascontiguousarray(crop), (h, h), interpolation=cv2.INTER_NEAREST)
        s = h / (2 * half)

        def px(x, y):
            return (int((x - state.pose[0]) / res * s + h / 2), int(h / 2 - (y - state.pose[1]) / res * s))

        best = getattr(ctrl.info, "best_states", None)
        if best is not None:
            pts = np.array([px(x, y) for x, y, _ in best], np.int32)
            cv2.polylines(crop, [pts.reshape(-1, 1, 2)], False, (255, 200, 0), 1, cv2.LINE_AA)
        cv2.circle(crop, (h // 2, h // 2), max(2, int(0.3 / res * s)), (255, 255, 255), 1)
        end = px(state.pose[0] + 0.6 * math.cos(state.pose[2]), state.pose[1] + 0.6 * math.sin(state.pose[2]))
        cv2.line(crop, (h // 2, h // 2), end, (255, 255, 255), 2)
        gx, gy = follower.current
        cv2.drawMarker(crop, px(gx, gy), (255, 0, 255), cv2.MARKER_CROSS, 10, 2)
        img = np.concatenate([cam, pred_img, crop], axis=1)
        if self.writer is None:
            self.writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), self.fps,
                                          (img.shape[1], img.shape[0]))
        self.writer.write(img)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.release()
