"""What the human-in-the-loop learner (hil/loop.py) hands back: the assessment of one image
before asking, the result of observing it, and the record of each pause."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import UserError
from ..labels import PairLabel
from .asks import Reason


@dataclass
class PauseRecord:
    frame_id: str
    n_labels: int
    annotation_s: float        # charged to the episode clock
    annotation_wall_s: float   # measured here
    retrain_s: float           # measured head retrain (from scratch)
    distance: float
    threshold: float


@dataclass
class ObserveResult:
    frame_id: str
    asked: bool                          # the robot stopped and labels were asked
    novel: bool
    distance: float                      # nearest-neighbour distance of the class token
    threshold: float                     # novelty threshold before this frame (inf: < 2 images)
    labels: list[PairLabel] = field(default_factory=list)
    annotation_s: float = 0.0            # charged human time (scripted: 1.5 s / 3.3 s per label)
    annotation_wall_s: float = 0.0
    retrain_s: float = 0.0
    prediction: object = None            # perception Prediction for this frame (after retraining)
    quit: bool = False                   # the annotator quit (labels so far are saved)
    reason: str | None = None            # why it asked (Reason's value; None: not asked)

    @property
    def pause_s(self) -> float:
        """Episode time the robot stands still for this frame."""
        return self.annotation_s + self.retrain_s


@dataclass
class Assessment:
    """What the learner made of one image before asking (`HilLearner.assess`): its prediction,
    its novelty and why to ask about it (None: nothing to ask). `HilLearner.ask` takes it."""
    image: str
    rgb: np.ndarray
    gt: np.ndarray | None
    sky: np.ndarray | None               # never picked (sky, and where they apply far and dark pixels)
    segments: np.ndarray | None
    feats: object
    prediction: object
    depth: np.ndarray | None
    novel: bool
    distance: float
    threshold: float
    reason: Reason | None
    target: tuple | None = None          # pixel (x, y) the intra pair starts on (a re-route ask)
    unfamiliar: tuple | None = None      # (blob mask, familiarity map) of an unfamiliar ask
    sim_time: float | None = None        # [s] the simulator's clock when the frame was taken

    def result(self) -> ObserveResult:
        """The ObserveResult of a frame that was not asked about."""
        return ObserveResult(self.image, False, False, self.distance, self.threshold, prediction=self.prediction)


def image_id_for(frame_id) -> str:
    if isinstance(frame_id, (int, np.integer)):
        return f"{int(frame_id):06d}"
    s = str(frame_id)
    if not s or any(c in s for c in "/\\\0") or s.startswith("."):
        raise UserError(f"frame id {frame_id!r} cannot name an image file")
    return s
