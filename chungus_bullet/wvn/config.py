"""WVN's settings: the `wvn` section of the run's config tree (run/config.py).

Every default is Wild Visual Navigation's own (Mattamala & Frey et al. 2024, its 2024 release)
unless its doc says "ours"; the choices a re-implementation has to make are explained in
docs/ARCHITECTURE.md, "WVN".
"""
from __future__ import annotations

from dataclasses import dataclass

from ..errors import UserError
from ..settings import documented, setting

SEGMENTATIONS = ("kmeans", "grid")
SPEED_NORMS = ("commanded", "fixed")


@documented
@dataclass(frozen=True)
class WvnConfig:
    """Wild Visual Navigation's settings, WVN's own defaults unless a doc says "ours"."""
    # supervision from proprioception (velocity tracking)
    kf_process_noise: float = setting(0.1, "Q of the 1-D Kalman filter on the tracking error")
    kf_measurement_noise: float = setting(10.0, "R of the 1-D Kalman filter on the tracking error")
    kf_initial_cov: float = setting(0.1, "the 1-D Kalman filter's initial covariance")
    sigmoid_slope: float = setting(20.0, "label = clamp(sigmoid(-slope * (x - cutoff)), 0.001, 1) of the "
                                         "filtered tracking error x")
    sigmoid_cutoff: float = setting(0.25, "the tracking error at which the label is 0.5 (see sigmoid_slope)")
    speed_norm: str = setting("commanded", "commanded | fixed. commanded (ours): the tracking error is ((v_cmd - "
                                           "v) / max(|v_cmd|, speed_floor))^2, so a stall reads 1 and free driving "
                                           "0 at any speed; fixed (WVN's): the mean over vx, vy of (v_cmd - v)^2 / "
                                           "1 m/s, which leaves a 0.5 m/s stall at label 0.92")
    speed_floor: float = setting(0.2, "[m/s] commanded: the smallest speed the error is relative to")
    # graphs and footprint
    supervision_spacing: float = setting(0.1, "[m] a supervision node every this much travel")
    mission_spacing: float = setting(0.2, "[m] a mission node (image, pose, segments) every this much travel")
    window: float = setting(3.0, "[m] of path: the images a new footprint is projected into")
    footprint_width: float = setting(0.3, "[m] WVN's Jackal robot_width (the body is 0.43 m)")
    footprint_z: float = setting(0.0, "[m] ours: the footprint is drawn on the ground (WVN: at base_link height, "
                                      "a few cm above it)")
    freeze_after_s: float = setting(30.0, "[s] a mission node's pixel mask is dropped and its labels frozen")
    # features and segments
    label_grid: tuple[int, int] = setting((60, 106), "ours: (rows, cols) the dense features, segments, footprint "
                                                     "masks and per-pixel inference live on (1/4 of the 240x424 "
                                                     "camera; WVN: 224x224); outputs are resized up")
    segmentation: str = setting("kmeans", "kmeans | grid: k-means over each image's features (cosine, STEGO's) "
                                          "or square cells of grid_cell label-grid pixels")
    segments: int = setting(20, "k-means clusters per image")
    kmeans_iters: int = setting(100, "k-means iterations per image")
    grid_cell: int = setting(8, "[label-grid px] grid segmentation's cell")
    # the head and its online training (in simulated time)
    hidden: tuple[int, int] = setting((256, 32), "the head's hidden layer sizes")
    lr: float = setting(1e-3, "the head's learning rate (Adam)")
    w_trav: float = setting(0.03, "weight of the traversability loss")
    w_reco: float = setting(0.5, "weight of the reconstruction loss")
    batch_nodes: int = setting(8, "mission nodes per gradient step, from the whole run")
    train_rate: float = setting(10.0, "[steps per simulated second] of online training")
    min_nodes: int = setting(5, "training starts when more than this many nodes have labels")
    confidence_k: float = setting(1.0, "confidence 1 below mu + (k-1) sigma, 0 above mu + (k+1) sigma (mu, sigma: "
                                       "the last batch's reconstruction errors of labelled pixels)")
    sync_s: float = setting(1.0, "[s] inference takes the learner's weights this often")
    # WVN (5 min)
    demo_s: float = setting(300.0, "[s] wvn-5min: of simulated teleoperation before the task")
    demo_speed: float = setting(0.5, "[m/s] wvn-5min: the scripted operator's speed (WVN's carrot follower)")
    demo_yaw_rate: float = setting(0.7, "[rad/s] wvn-5min: the scripted operator's yaw-rate limit")
    demo_keep_nodes: bool = setting(True, "wvn-5min: the task trains on the demonstration's nodes too (WVN's own "
                                          "checkpoint carries only weights, optimiser and confidence)")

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
