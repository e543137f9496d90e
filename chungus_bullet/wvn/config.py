"""WVN's settings: the `wvn` section of the run's config tree (run/config.py).

Every default is Wild Visual Navigation's own (Mattamala & Frey et al. 2024, its 2024 release)
unless the comment says "ours"; the choices a re-implementation has to make are explained in
docs/ARCHITECTURE.md, "WVN".
"""
from __future__ import annotations

from dataclasses import dataclass

from ..errors import UserError

SEGMENTATIONS = ("kmeans", "grid")
SPEED_NORMS = ("commanded", "fixed")


@dataclass(frozen=True)
class WvnConfig:
    # supervision from proprioception (velocity tracking)
    kf_process_noise: float = 0.1       # Q of the 1-D Kalman filter on the tracking error
    kf_measurement_noise: float = 10.0  # R
    kf_initial_cov: float = 0.1
    sigmoid_slope: float = 20.0         # label = clamp(sigmoid(-slope * (x - cutoff)), 0.001, 1)
    sigmoid_cutoff: float = 0.25
    speed_norm: str = "commanded"       # commanded | fixed. commanded (ours): the tracking error is
                                        #     ((v_cmd - v) / max(|v_cmd|, speed_floor))^2, so a stall
                                        #     reads 1 and free driving 0 at any speed; fixed (WVN's):
                                        #     the mean over vx, vy of (v_cmd - v)^2 / 1 m/s, which
                                        #     leaves a 0.5 m/s stall at label 0.92
    speed_floor: float = 0.2            # [m/s] commanded: the smallest speed the error is relative to
    # graphs and footprint
    supervision_spacing: float = 0.1    # [m] a supervision node every this much travel
    mission_spacing: float = 0.2        # [m] a mission node (image, pose, segments) every this much
    window: float = 3.0                 # [m] of path: the images a new footprint is projected into
    footprint_width: float = 0.3        # [m] WVN's Jackal robot_width (the body is 0.43 m)
    footprint_z: float = 0.0            # [m] ours: the footprint is drawn on the ground (WVN: at
                                        #     base_link height, a few cm above it)
    freeze_after_s: float = 30.0        # [s] a mission node's pixel mask is dropped and its labels frozen
    # features and segments
    label_grid: tuple[int, int] = (60, 106)   # ours: (rows, cols) the dense features, segments,
                                        #     footprint masks and per-pixel inference live on (1/4 of
                                        #     the 240x424 camera; WVN: 224x224); outputs are resized up
    segmentation: str = "kmeans"        # kmeans | grid: k-means over each image's features (cosine,
                                        #     STEGO's) or square cells of grid_cell label-grid pixels
    segments: int = 20                  # k-means clusters per image
    kmeans_iters: int = 100
    grid_cell: int = 8                  # [label-grid px] grid segmentation's cell
    # the head and its online training (in simulated time)
    hidden: tuple[int, int] = (256, 32)
    lr: float = 1e-3
    w_trav: float = 0.03
    w_reco: float = 0.5
    batch_nodes: int = 8                # mission nodes per gradient step, from the whole run
    train_rate: float = 10.0            # [steps per simulated second]
    min_nodes: int = 5                  # training starts when more than this many nodes have labels
    confidence_k: float = 1.0           # confidence 1 below mu + (k-1) sigma, 0 above mu + (k+1) sigma
    sync_s: float = 1.0                 # [s] inference takes the learner's weights this often
    # WVN (5 min)
    demo_s: float = 300.0               # [s] of simulated teleoperation before the task
    demo_speed: float = 0.5             # [m/s] the scripted operator's speed (WVN's carrot follower)
    demo_yaw_rate: float = 0.7          # [rad/s]
    demo_keep_nodes: bool = True        # the task trains on the demonstration's nodes too (WVN's own
                                        #     checkpoint carries only weights, optimiser and confidence)

    def __post_init__(self):
        if self.segmentation not in SEGMENTATIONS:
            raise UserError(f"wvn.segmentation must be one of {', '.join(SEGMENTATIONS)}, got {self.segmentation!r}")
        if self.speed_norm not in SPEED_NORMS:
            raise UserError(f"wvn.speed_norm must be one of {', '.join(SPEED_NORMS)}, got {self.speed_norm!r}")
        for name in ("kf_process_noise", "kf_measurement_noise", "kf_initial_cov", "sigmoid_slope", "speed_floor",
                     "supervision_spacing", "mission_spacing", "window", "footprint_width", "freeze_after_s",
                     "lr", "train_rate", "sync_s", "demo_speed", "demo_yaw_rate"):
            if not getattr(self, name) > 0:
                raise UserError(f"wvn.{name} must be positive, got {getattr(self, name)!r}")
        if not self.demo_s >= 0:
            raise UserError(f"wvn.demo_s must be >= 0, got {self.demo_s!r}")
        if min(self.label_grid) < 8 or min(self.hidden) < 1 or self.segments < 2 or self.grid_cell < 1:
            raise UserError("wvn: label_grid sides >= 8, hidden sizes >= 1, segments >= 2, grid_cell >= 1")
        if self.batch_nodes < 1 or self.min_nodes < 0 or self.kmeans_iters < 1:
            raise UserError("wvn: batch_nodes >= 1, min_nodes >= 0, kmeans_iters >= 1")
