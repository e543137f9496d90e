"""An episode's result: what result.json holds (EpisodeResult) and how it is read back."""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np


@dataclass
class EpisodeResult:
    world: str
    task: str
    method: str
    seed: int
    success: bool
    outcome: str                         # success | crash | stuck | timeout | quit | error (the annotator failed)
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
    asks: dict = field(default_factory=dict)   # labelled images per reason (hil.asks.Reason): {"novel": 20, ...}
    backbone: str | None = None          # vision methods: the feature backbone's name
    notes: list = field(default_factory=list)
    out_dir: str | None = None
    environment: str | None = None       # CPU and library versions (provenance.py): episodes are
                                         #     deterministic within one, not across them
    code: str | None = None              # the package version and git commit that ran it (provenance.py)
    shortest_path_m: float | None = None  # shortest feasible route on the ground truth (sets the timeout)
    timeout_s: float | None = None       # [s] of driving this episode was allowed
    config: dict | None = None           # the resolved config tree that ran it (run/config.py)
    method_stats: dict = field(default_factory=dict)   # what the method reports of itself (WVN: its
                                         #     labels, nodes, training steps, loss, demonstration)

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

    @classmethod
    def from_json(cls, text: str) -> EpisodeResult:
        data = json.loads(text)
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in names})

    @classmethod
    def load(cls, path: str | Path) -> EpisodeResult:
        """An episode folder's result.json (or the file itself)."""
        p = Path(path)
        return cls.from_json((p / "result.json" if p.is_dir() else p).read_text())


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)
