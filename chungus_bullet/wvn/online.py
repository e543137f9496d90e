"""WVN as a traversability source for the camera map (nav/methods.py VisionMethod's predictor):
supervision and training every control tick, features, mission nodes and per-pixel inference
every camera frame, all on simulated time (docs/ARCHITECTURE.md, "WVN").

    wvn = WvnPredictor(WvnConfig(), backbone, seed)
    wvn.on_tick(state)                      # every tick: odometer, label, footprint, training, sync
    trav, _ = wvn.assess(frame, tick)       # every frame: (H, W) raw traversability for the map

The map gets the raw sigmoid, as WVN's elevation_mapping_cupy layer does: confidence acts only in
training, where unfamiliar features are pushed towards 0. Cells never seen keep the map's prior,
as for every vision method here.
"""
from __future__ import annotations

import time

import cv2
import numpy as np
import torch

from ..perception.base import Backbone
from .config import WvnConfig
from .graph import WvnGraph
from .learner import OnlineLearner
from .segments import dense_features, grid_segments, kmeans_segments, segment_means
from .supervision import SupervisionGenerator

TRACE_S = 5.0              # [s] of simulated time between two rows of the stats' trace


class WvnPredictor:
    """WVN as a `nav.methods.Predictor`: it learns online from the drive's proprioception
    (`on_tick`) and never asks a person."""
    can_request = False

    def __init__(self, config: WvnConfig, backbone, seed: int, image_size: tuple[int, int] = (240, 424)):
        self.config = config
        self.backbone = backbone
        self.graph = WvnGraph(config, image_size)
        self.learner = OnlineLearner(config, backbone.dim, seed)
        self.supervision = SupervisionGenerator(config)
        self.kmeans_gen = torch.Generator().manual_seed(int(seed) ^ 0x5EED)
        self.in_demo = False
        self.state = None
        self.label = None                 # the last supervision label
        self.last = None                  # (trav, conf) on the label grid of the last frame
        self.ms = {"features": 0.0, "inference": 0.0, "learning": 0.0}
        self.calls = {"features": 0, "inference": 0, "learning": 0}
        self.demo_stats: dict | None = None
        self.trace: list[dict] = []       # every TRACE_S of the task: what WVN had and said
        self._traced = -1e9

    # ------------------------------------------------------------------ every tick
    def on_tick(self, state) -> None:
        t0 = time.perf_counter()
        self.state = state
        t, pose = float(state.t), np.asarray(state.pose, float)
        self.graph.move(t, pose)
        self.label = self.supervision.update(float(state.cmd[0]), float(state.vel[0]))
        self.graph.add_supervision(t, pose, self.label)
        self.learner.train_until(t, self.graph.valid_nodes())
        if not self.in_demo:
            self.learner.sync(t)
        self._time("learning", t0)

    # ------------------------------------------------------------------ every frame
    def observe(self, frame) -> torch.Tensor:
        """Features of a camera frame on the label grid, (D, h, w); a mission node when the robot
        moved mission_spacing since the last."""
        t0 = time.perf_counter()
        c = self.config
        coarse = self.backbone(Backbone.prepare(frame.rgb))
        grid = coarse.full_grid()
        dense = dense_features(grid, c.label_grid)
        st = self.state
        if st is not None and self.graph.wants_mission(st.pose):
            if c.segmentation == "kmeans":
                seg = kmeans_segments(grid, dense, c.segments, self.kmeans_gen, c.kmeans_iters)
            else:
                seg = grid_segments(c.label_grid, c.grid_cell)
            self.graph.add_mission(float(st.t), st.pose, frame.T_world_cam, frame.K, seg,
                                   segment_means(dense, seg), demo=self.in_demo)
        self._time("features", t0)
        return dense

    @property
    def backbone_name(self) -> str:
        return self.backbone.name

    def request(self, req) -> None:
        pass

    def ask(self, assessment):
        raise RuntimeError("WVN never asks")

    def status(self) -> str:
        return f"self-labelled {len(self.graph.valid_nodes())} img"

    def assess(self, frame, tick, visible=None, at=None):
        dense = self.observe(frame)
        t0 = time.perf_counter()
        trav, conf = self.learner.predict(dense)
        self.last = (trav, conf)
        st = self.state
        if st is not None and float(st.t) - self._traced >= TRACE_S - 1e-9:
            self._traced = float(st.t)
            lower = slice(trav.shape[0] // 2, None)          # the ground half of the image
            self.trace.append({"t": round(float(st.t), 1), "label": round(float(self.label or 1.0), 3),
                               "labelled_nodes": len(self.graph.valid_nodes()), "steps": self.learner.steps,
                               "mu": round(self.learner.infer_conf[0], 5), "sigma": round(self.learner.infer_conf[1], 5),
                               "confident": round(float((conf[lower] > 0.5).mean()), 3),
                               "trav": round(float(trav[lower].mean()), 3)})
        H, W = np.asarray(frame.rgb).shape[:2]
        out = cv2.resize(trav.astype(np.float32), (W, H), interpolation=cv2.INTER_LINEAR)
        self._time("inference", t0)
        return out, None

    def confidence_image(self, shape) -> np.ndarray | None:
        if self.last is None:
            return None
        return cv2.resize(self.last[1].astype(np.float32), (shape[1], shape[0]), interpolation=cv2.INTER_LINEAR)

    # ------------------------------------------------------------------ the demonstration
    def begin_demo(self) -> None:
        self.in_demo = True

    def end_demo(self, stats: dict) -> None:
        """The task starts from the demonstration's weights, optimiser and confidence (and its
        nodes, with wvn.demo_keep_nodes), on a new path and a new clock."""
        self.in_demo = False
        self.demo_stats = dict(stats, train_steps=self.learner.steps, mission_nodes=len(self.graph.nodes),
                               labelled_nodes=len(self.graph.valid_nodes()),
                               supervision_nodes=self.graph.supervision_nodes)
        self.graph.new_chain()
        if not self.config.demo_keep_nodes:
            self.graph.drop_nodes()
        self.learner.new_clock()
        self.learner.sync(0.0, force=True)
        self.supervision = SupervisionGenerator(self.config)

    # ------------------------------------------------------------------ reporting
    def _time(self, what: str, t0: float) -> None:
        self.ms[what] += 1e3 * (time.perf_counter() - t0)
        self.calls[what] += 1

    def stats(self) -> dict:
        g, lr = self.graph, self.learner
        task_nodes = [n for n in g.nodes if not n.demo]
        out = {"train_steps": lr.steps, "mission_nodes": len(task_nodes),
               "labelled_nodes": sum(n.valid for n in task_nodes), "supervision_nodes": g.supervision_nodes,
               "projections": g.projections, "confidence_mu": round(lr.conf.mu, 6),
               "confidence_sigma": round(lr.conf.sigma, 6),
               "loss": None if lr.last_loss is None else {k: round(v, 6) for k, v in lr.last_loss.items()},
               "ms_per_call": {k: round(self.ms[k] / max(self.calls[k], 1), 3) for k in self.ms}}
        out["trace"] = self.trace
        if self.demo_stats is not None:
            out["demo"] = self.demo_stats
        return out
